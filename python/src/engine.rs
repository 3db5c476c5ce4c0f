//! `Engine`: one environment (wrapped by `rl2.AdnEnv`).

use super::*;

/// One environment (wrapped by `rl2.AdnEnv`).
#[pyclass(module = "rl2._rl2")]
pub(crate) struct Engine {
    slot: Slot,
    /// The reference policies by name, created on first use.
    policies: Vec<(String, Mutex<Box<dyn Policy + Send>>)>,
}

#[pymethods]
impl Engine {
    #[new]
    #[pyo3(signature = (case, penalty_json=None, penalty_file=None, observation="tariff", day=None, shield=false))]
    fn new(
        case: PathBuf,
        penalty_json: Option<&str>,
        penalty_file: Option<PathBuf>,
        observation: &str,
        day: Option<&str>,
        shield: bool,
    ) -> PyResult<Engine> {
        let slot = slots(
            case,
            1,
            penalty_json,
            penalty_file,
            observation,
            day,
            shield,
        )?
        .pop()
        .ok_or_else(|| value_error("no environment"))?;
        Ok(Engine {
            slot,
            policies: Vec::new(),
        })
    }

    /// Starts an episode: on `day` if given, else on the day fixed at construction, else
    /// on a training day drawn with the scenario's noise from the generator (reseeded
    /// with `seed` if given).
    #[pyo3(signature = (seed=None, day=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        day: Option<&str>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let day = parse_day(self.slot.env.scenario(), day)?;
        self.slot.reset(seed, day);
        Ok(obs_array(py, self.slot.env.observation()))
    }

    /// One step: `(obs, r', terminated, truncated, info)`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
        let dim = self.slot.action.len();
        let view = action.as_array();
        if view.shape() != [dim] {
            return Err(value_error(format!(
                "action must have shape ({dim},), got {:?}",
                view.shape()
            )));
        }
        for (x, &y) in self.slot.action.iter_mut().zip(view.iter()) {
            *x = y;
        }
        check_action(&self.slot.action, dim, "action")?;
        self.slot.step();
        let r = self.slot.env.last_result();
        let (reward, term, trunc) = (r.final_reward, r.terminated, r.truncated);
        let info = info_dict(py, r, self.slot.guard.as_ref())?;
        Ok((
            obs_array(py, self.slot.env.observation()),
            reward,
            term,
            trunc,
            info,
        ))
    }

    /// The action the reference policy `name` (`idle`, `rule`, `constant:X`,
    /// `mpc:FORECAST`) takes in the current state.
    fn policy_action<'py>(
        &mut self,
        py: Python<'py>,
        name: &str,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let k = match self.policies.iter().position(|(n, _)| n == name) {
            Some(k) => k,
            None => {
                let p = reference_policy(name, &self.slot.env.scenario_arc())?;
                self.policies.push((name.to_string(), Mutex::new(p)));
                self.policies.len() - 1
            }
        };
        let mut a = vec![0.0; self.slot.env.action_dim()];
        let mut policy = self.policies[k].1.lock().map_err(value_error)?;
        policy.act(&self.slot.env, &mut a);
        Ok(Array1::from_vec(a).into_pyarray(py))
    }

    /// The summary of the episode so far (the keys of `rl2 simulate --json`).
    fn day_summary(&self, policy: &str) -> PyResult<String> {
        let env = &self.slot.env;
        let v = env
            .day_metrics()
            .summary_json(&env.scenario().name, policy)
            .map_err(value_error)?;
        Ok(v.to_string())
    }

    #[getter]
    fn observation_names(&self) -> Vec<String> {
        self.slot.env.observation_names()
    }

    #[getter]
    fn action_dim(&self) -> usize {
        self.slot.env.action_dim()
    }

    #[getter]
    fn observation_dim(&self) -> usize {
        self.slot.env.observation_dim()
    }

    #[getter]
    fn steps(&self) -> usize {
        self.slot.env.scenario().steps
    }

    #[getter]
    fn scenario_name(&self) -> String {
        self.slot.env.scenario().name.clone()
    }

    #[getter]
    fn test_day(&self) -> String {
        self.slot.env.scenario().test_day().to_string()
    }

    #[getter]
    fn validation_days(&self) -> Vec<String> {
        let s = self.slot.env.scenario();
        s.validation_days().iter().map(Day::to_string).collect()
    }

    /// The day of the current episode.
    #[getter]
    fn day(&self) -> String {
        self.slot.env.day().to_string()
    }
}
