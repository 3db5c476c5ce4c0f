//! `VecEngine`: n environment copies stepped in one call (wrapped by `rl2.AdnVecEnv`).

use super::*;

/// What one copy's step returns to the batch.
#[derive(Clone, Copy, Default)]
struct Out {
    reward: f64,
    terminated: bool,
    truncated: bool,
    cost_k: f64,
    voltage_penalty: f64,
    branch_penalty: f64,
    vvr: f64,
    bvr: f64,
    pf_failed: bool,
}

impl Out {
    fn of(r: &StepResult) -> Out {
        Out {
            reward: r.final_reward,
            terminated: r.terminated,
            truncated: r.truncated,
            cost_k: r.cost_k,
            voltage_penalty: r.voltage_penalty,
            branch_penalty: r.branch_penalty,
            vvr: r.vvr,
            bvr: r.bvr,
            pf_failed: r.pf_failed,
        }
    }
}

/// Below this many copies a batch steps on the calling thread (the pool's hand-off costs
/// more than it saves on a few 5 µs steps).
const PARALLEL_FROM: usize = 16;

/// n environment copies stepped in one call (wrapped by `rl2.AdnVecEnv`). A copy whose
/// episode ended at the previous call is reset at this call instead of stepped
/// (gymnasium's next-step autoreset): its row holds the first observation of the new
/// episode, reward 0 and both flags false.
#[pyclass(module = "rl2._rl2")]
pub(crate) struct VecEngine {
    slots: Vec<Slot>,
    ended: Vec<bool>,
    outs: Vec<Out>,
    obs: Vec<f32>,
}

impl VecEngine {
    fn obs_dim(&self) -> usize {
        self.slots.first().map_or(0, |s| s.env.observation_dim())
    }

    fn obs_batch<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let shape = (self.slots.len(), self.obs_dim());
        let a = Array2::from_shape_vec(shape, self.obs.clone()).map_err(value_error)?;
        Ok(a.into_pyarray(py))
    }
}

#[pymethods]
impl VecEngine {
    #[new]
    #[pyo3(signature = (case, n, penalty_json=None, penalty_file=None, observation="tariff", day=None, shield=false))]
    fn new(
        case: PathBuf,
        n: usize,
        penalty_json: Option<&str>,
        penalty_file: Option<PathBuf>,
        observation: &str,
        day: Option<&str>,
        shield: bool,
    ) -> PyResult<VecEngine> {
        if n == 0 {
            return Err(value_error("n must be at least 1"));
        }
        let slots = slots(
            case,
            n,
            penalty_json,
            penalty_file,
            observation,
            day,
            shield,
        )?;
        let d = slots[0].env.observation_dim();
        Ok(VecEngine {
            ended: vec![false; n],
            outs: vec![Out::default(); n],
            obs: vec![0.0; n * d],
            slots,
        })
    }

    /// Resets every copy; copy k is reseeded with `seeds[k]` when seeds are given.
    #[pyo3(signature = (seeds=None, day=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<Vec<u64>>,
        day: Option<&str>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = self.slots.len();
        if let Some(s) = &seeds {
            if s.len() != n {
                return Err(value_error(format!(
                    "seeds must have one entry per environment ({n}), got {}",
                    s.len()
                )));
            }
        }
        let day = parse_day(self.slots[0].env.scenario(), day)?;
        let d = self.obs_dim();
        for (k, slot) in self.slots.iter_mut().enumerate() {
            slot.reset(seeds.as_ref().map(|s| s[k]), day);
            write_obs(slot.env.observation(), &mut self.obs[k * d..(k + 1) * d]);
        }
        self.ended.fill(false);
        self.obs_batch(py)
    }

    /// One step of every copy with `actions` of shape `(n, action_dim)`:
    /// `(obs, r', terminated, truncated, info)` with `info` a dict of arrays.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyDict>,
    )> {
        let n = self.slots.len();
        let a_dim = self.slots[0].action.len();
        let view = actions.as_array();
        let shape = view.shape();
        if shape != [n, a_dim] {
            return Err(value_error(format!(
                "actions must have shape ({n}, {a_dim}), got {shape:?}"
            )));
        }
        for (k, slot) in self.slots.iter_mut().enumerate() {
            let row = view.index_axis(Axis(0), k);
            for (x, &y) in slot.action.iter_mut().zip(row.iter()) {
                *x = y;
            }
            check_action(&slot.action, a_dim, &format!("actions[{k}]"))?;
        }
        let d = self.obs_dim();
        let (slots, ended, outs, obs) = (
            &mut self.slots,
            &mut self.ended,
            &mut self.outs,
            &mut self.obs,
        );
        let one =
            |((slot, ended), (out, obs)): ((&mut Slot, &mut bool), (&mut Out, &mut [f32]))| {
                if *ended {
                    slot.reset(None, None);
                    *out = Out::default();
                    *ended = false;
                } else {
                    *out = Out::of(slot.step());
                    *ended = out.terminated || out.truncated;
                }
                write_obs(slot.env.observation(), obs);
            };
        py.detach(|| {
            if n >= PARALLEL_FROM {
                slots
                    .par_iter_mut()
                    .zip(ended.par_iter_mut())
                    .zip(outs.par_iter_mut().zip(obs.par_chunks_mut(d)))
                    .for_each(one);
            } else {
                slots
                    .iter_mut()
                    .zip(ended.iter_mut())
                    .zip(outs.iter_mut().zip(obs.chunks_mut(d)))
                    .for_each(one);
            }
        });
        let col = |f: fn(&Out) -> f64| -> Bound<'py, PyArray1<f64>> {
            Array1::from_iter(self.outs.iter().map(f)).into_pyarray(py)
        };
        let flag = |f: fn(&Out) -> bool| -> Bound<'py, PyArray1<bool>> {
            Array1::from_iter(self.outs.iter().map(f)).into_pyarray(py)
        };
        let info = PyDict::new(py);
        info.set_item("cost_k", col(|o| o.cost_k))?;
        info.set_item("voltage_penalty", col(|o| o.voltage_penalty))?;
        info.set_item("branch_penalty", col(|o| o.branch_penalty))?;
        info.set_item("vvr", col(|o| o.vvr))?;
        info.set_item("bvr", col(|o| o.bvr))?;
        info.set_item("pf_failed", flag(|o| o.pf_failed))?;
        Ok((
            self.obs_batch(py)?,
            col(|o| o.reward),
            flag(|o| o.terminated),
            flag(|o| o.truncated),
            info,
        ))
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.slots.len()
    }

    #[getter]
    fn action_dim(&self) -> usize {
        self.slots[0].action.len()
    }

    #[getter]
    fn observation_dim(&self) -> usize {
        self.obs_dim()
    }

    #[getter]
    fn observation_names(&self) -> Vec<String> {
        self.slots[0].env.observation_names()
    }
}
