//! Integration tests of `rl2::nn`: every op against central finite differences, the MLP's
//! parameter gradients, Adam against a hand computation, the learning-rate schedule, and
//! the parameter file format.
//!
//! Finite differences run in f32 (the engine's type) with step `h = 1e-2` on a loss
//! `L = Σ y ⊙ R` (random `R`) summed in f64 from the op's output; inputs are drawn away
//! from kinks (ReLU at 0, clamp bounds, min ties) by more than `h`. Truncation error is
//! `O(h²)` and rounding `≈ 1e-7·|L|/h`, so an analytic gradient within `2e-3` (absolute,
//! or relative to its size when above 1) is correct, while a wrong derivative misses by
//! O(1).

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rl2::nn::{
    load_params, save_params, Activation, Adam, AdamConfig, ExpDecay, Graph, Matrix, Mlp, NnError,
    ParamStore, Tape, Var,
};

const H: f32 = 1e-2;
const TOL: f32 = 2e-3;

/// Uniform in ±[lo, hi] (random sign), so values keep `lo` away from zero.
fn away_from_zero(rng: &mut StdRng, r: usize, c: usize, lo: f32, hi: f32) -> Matrix {
    Matrix::from_fn(r, c, |_, _| {
        let m = rng.random_range(lo..hi);
        if rng.random::<bool>() {
            m
        } else {
            -m
        }
    })
}

fn uniform(rng: &mut StdRng, r: usize, c: usize, lo: f32, hi: f32) -> Matrix {
    Matrix::from_fn(r, c, |_, _| rng.random_range(lo..hi))
}

/// Check `∂L/∂input` for every input and element, `L = Σ build(inputs) ⊙ R`.
fn check(name: &str, inputs: Vec<Matrix>, build: impl Fn(&mut Graph, &[Var]) -> Var) {
    let inputs = &inputs[..];
    let store = ParamStore::new();
    let mut tape = Tape::new();
    let mut rng = StdRng::seed_from_u64(99);
    // Forward once to learn the output shape, then fix the weights R.
    let out_shape = {
        let mut g = tape.record(&store);
        let vs: Vec<Var> = inputs.iter().map(|m| g.input(m)).collect();
        let y = build(&mut g, &vs);
        g.value(y).shape()
    };
    let r = uniform(&mut rng, out_shape.0, out_shape.1, -1.0, 1.0);
    let loss_of = |tape: &mut Tape, xs: &[Matrix]| -> f64 {
        let mut g = tape.record(&store);
        let vs: Vec<Var> = xs.iter().map(|m| g.input(m)).collect();
        let y = build(&mut g, &vs);
        g.value(y)
            .as_slice()
            .iter()
            .zip(r.as_slice())
            .map(|(&a, &b)| a as f64 * b as f64)
            .sum()
    };
    let analytic: Vec<Matrix> = {
        let mut g = tape.record(&store);
        let vs: Vec<Var> = inputs.iter().map(|m| g.input_with_grad(m)).collect();
        let y = build(&mut g, &vs);
        let rv = g.input(&r);
        let p = g.mul(y, rv);
        let l = g.sum(p);
        g.backward(l);
        vs.iter()
            .zip(inputs)
            .map(|(&v, m)| {
                tape.grad(v)
                    .cloned()
                    .unwrap_or_else(|| Matrix::zeros(m.rows(), m.cols()))
            })
            .collect()
    };
    let mut xs = inputs.to_vec();
    for (i, input) in inputs.iter().enumerate() {
        for k in 0..input.len() {
            let x0 = input.as_slice()[k];
            xs[i].as_mut_slice()[k] = x0 + H;
            let up = loss_of(&mut tape, &xs);
            xs[i].as_mut_slice()[k] = x0 - H;
            let down = loss_of(&mut tape, &xs);
            xs[i].as_mut_slice()[k] = x0;
            let fd = ((up - down) / (2.0 * H as f64)) as f32;
            let ad = analytic[i].as_slice()[k];
            assert!(
                (fd - ad).abs() <= TOL * ad.abs().max(1.0),
                "{name}: ∂L/∂input{i}[{k}] analytic {ad} vs finite difference {fd}"
            );
        }
    }
}

#[test]
fn gradients_of_matrix_products() {
    let mut rng = StdRng::seed_from_u64(1);
    let a = uniform(&mut rng, 4, 3, -1.0, 1.0);
    let b = uniform(&mut rng, 3, 5, -1.0, 1.0);
    check("matmul", vec![a.clone(), b.clone()], |g, v| {
        g.matmul(v[0], v[1])
    });
    let bias = uniform(&mut rng, 1, 5, -1.0, 1.0);
    check("linear", vec![a.clone(), b, bias.clone()], |g, v| {
        g.linear(v[0], v[1], v[2])
    });
    // Fused linear + ReLU, with a bias that keeps every pre-activation ≥ 0.05 away from
    // the kink (more than any perturbation h moves it).
    let w = uniform(&mut rng, 3, 5, -1.0, 1.0);
    let pre = Matrix::from_fn(4, 5, |i, j| (0..3).map(|k| a.get(i, k) * w.get(k, j)).sum());
    let shift = Matrix::from_fn(1, 5, |_, j| {
        let c = (0..4)
            .map(|i| pre.get(i, j))
            .fold(f32::INFINITY, |m, v| m.min(v.abs()));
        if c < 0.1 {
            0.3
        } else {
            0.0
        }
    });
    for i in 0..4 {
        for j in 0..5 {
            assert!(
                (pre.get(i, j) + shift.get(0, j)).abs() > 0.05,
                "test inputs too close to the ReLU kink"
            );
        }
    }
    check("linear_relu", vec![a.clone(), w, shift], |g, v| {
        g.linear_relu(v[0], v[1], v[2])
    });
    let x = uniform(&mut rng, 4, 5, -1.0, 1.0);
    check("add_bias", vec![x, bias], |g, v| g.add_bias(v[0], v[1]));
}

#[test]
fn gradients_of_element_wise_binary_ops() {
    let mut rng = StdRng::seed_from_u64(2);
    let a = uniform(&mut rng, 3, 4, -2.0, 2.0);
    let b = Matrix::from_fn(3, 4, |i, j| {
        // b = a ± (0.1..1): never within h of a tie.
        let d = 0.1 + 0.9 * ((i * 4 + j) as f32 * 0.61).fract();
        a.get(i, j) + if (i + j) % 2 == 0 { d } else { -d }
    });
    check("add", vec![a.clone(), b.clone()], |g, v| g.add(v[0], v[1]));
    check("sub", vec![a.clone(), b.clone()], |g, v| g.sub(v[0], v[1]));
    check("mul", vec![a.clone(), b.clone()], |g, v| g.mul(v[0], v[1]));
    check("min", vec![a.clone(), b.clone()], |g, v| g.min(v[0], v[1]));
    // The same node as both inputs: contributions must add (∂(x ⊙ x) = 2x).
    check("mul(x, x)", vec![a.clone()], |g, v| g.mul(v[0], v[0]));
    let s = Matrix::from_vec(1, 1, vec![0.7]);
    check("mul_scalar_var", vec![a, s], |g, v| {
        g.mul_scalar_var(v[0], v[1])
    });
}

#[test]
fn gradients_of_element_wise_unary_ops() {
    let mut rng = StdRng::seed_from_u64(3);
    let x = away_from_zero(&mut rng, 3, 5, 0.05, 2.0);
    check("relu", vec![x.clone()], |g, v| g.relu(v[0]));
    check("tanh", vec![x.clone()], |g, v| g.tanh(v[0]));
    check("exp", vec![x.clone()], |g, v| g.exp(v[0]));
    check("softplus", vec![x.clone()], |g, v| g.softplus(v[0]));
    check("square", vec![x.clone()], |g, v| g.square(v[0]));
    check("scale", vec![x.clone()], |g, v| g.scale(v[0], -1.7));
    check("neg", vec![x.clone()], |g, v| g.neg(v[0]));
    check("add_scalar", vec![x.clone()], |g, v| {
        g.add_scalar(v[0], 0.3)
    });
    // Clamp bounds at ±1 while |x| avoids [0.95, 1.05].
    let xc = Matrix::from_fn(3, 5, |i, j| {
        let v = x.get(i, j);
        if (0.95..1.05).contains(&v.abs()) {
            v * 0.5
        } else {
            v
        }
    });
    check("clamp", vec![xc], |g, v| g.clamp(v[0], -1.0, 1.0));
    let pos = uniform(&mut rng, 3, 5, 0.5, 3.0);
    check("log", vec![pos], |g, v| g.log(v[0]));
    // Softplus in its stable regimes: large positive and negative arguments.
    let wide = Matrix::from_vec(1, 4, vec![-30.0, -8.0, 8.0, 30.0]);
    check("softplus (wide)", vec![wide], |g, v| g.softplus(v[0]));
}

#[test]
fn gradients_of_shape_ops_and_reductions() {
    let mut rng = StdRng::seed_from_u64(4);
    let a = uniform(&mut rng, 3, 2, -1.0, 1.0);
    let b = uniform(&mut rng, 3, 4, -1.0, 1.0);
    check("concat_cols", vec![a.clone(), b.clone()], |g, v| {
        g.concat_cols(v[0], v[1])
    });
    check("slice_cols", vec![b.clone()], |g, v| {
        g.slice_cols(v[0], 1, 2)
    });
    // Two slices of one node (the actor's mean and log-std halves) both reach it.
    check("slice_cols ×2", vec![b.clone()], |g, v| {
        let l = g.slice_cols(v[0], 0, 2);
        let r = g.slice_cols(v[0], 2, 2);
        let r = g.exp(r);
        g.mul(l, r)
    });
    check("sum", vec![b.clone()], |g, v| g.sum(v[0]));
    check("mean", vec![b.clone()], |g, v| g.mean(v[0]));
    check("row_sum", vec![b], |g, v| g.row_sum(v[0]));
}

#[test]
fn gradients_of_a_tanh_gaussian_log_prob_chain() {
    // The actor head: u = μ + e^{log σ} ξ, logp = Σ −log σ − 2(log 2 − u − softplus(−2u)).
    let mut rng = StdRng::seed_from_u64(5);
    let mu = uniform(&mut rng, 4, 3, -1.0, 1.0);
    let log_std = uniform(&mut rng, 4, 3, -1.0, 0.5);
    let xi = uniform(&mut rng, 4, 3, -2.0, 2.0);
    check("tanh-gaussian", vec![mu, log_std], |g, v| {
        let xi = g.input(&xi);
        let std = g.exp(v[1]);
        let n = g.mul(std, xi);
        let u = g.add(v[0], n);
        let m2u = g.scale(u, -2.0);
        let sp = g.softplus(m2u);
        let t = g.add(u, sp);
        let t = g.add_scalar(t, -std::f32::consts::LN_2);
        let corr = g.scale(t, -2.0);
        let s = g.add(v[1], corr);
        let s = g.row_sum(s);
        g.neg(s)
    });
}

#[test]
fn mlp_parameter_gradients_match_finite_differences() {
    let mut rng = StdRng::seed_from_u64(6);
    let mut store = ParamStore::new();
    let mlp = Mlp::new(&mut store, "net", &[3, 8, 8, 2], Activation::Tanh, &mut rng);
    let x = uniform(&mut rng, 5, 3, -1.0, 1.0);
    let mut tape = Tape::new();
    let loss = |tape: &mut Tape, store: &ParamStore| -> f64 {
        let mut g = tape.record(store);
        let xv = g.input(&x);
        let y = mlp.forward(&mut g, xv, true);
        let y = g.square(y);
        g.value(y).as_slice().iter().map(|&v| v as f64).sum::<f64>() / 10.0
    };
    {
        let mut g = tape.record(&store);
        let xv = g.input(&x);
        let y = mlp.forward(&mut g, xv, true);
        let y = g.square(y);
        let l = g.mean(y);
        g.backward(l);
    }
    let analytic: Vec<Matrix> = mlp
        .params()
        .iter()
        .map(|&p| tape.param_grad(p).unwrap().clone())
        .collect();
    let mut probe = store.clone();
    for (k, &p) in mlp.params().iter().enumerate() {
        for e in 0..store.value(p).len() {
            let w0 = store.value(p).as_slice()[e];
            probe.value_mut(p).as_mut_slice()[e] = w0 + H;
            let up = loss(&mut tape, &probe);
            probe.value_mut(p).as_mut_slice()[e] = w0 - H;
            let down = loss(&mut tape, &probe);
            probe.value_mut(p).as_mut_slice()[e] = w0;
            let fd = ((up - down) / (2.0 * H as f64)) as f32;
            let ad = analytic[k].as_slice()[e];
            assert!(
                (fd - ad).abs() <= TOL * ad.abs().max(1.0),
                "{}[{e}]: {ad} vs {fd}",
                store.name(p)
            );
        }
    }
}

#[test]
fn adam_one_step_matches_hand_computation() {
    let mut store = ParamStore::new();
    let p = store.add("p", Matrix::from_vec(1, 3, vec![1.0, -2.0, 0.5]));
    let mut adam = Adam::new(vec![p], &store, AdamConfig::default());
    let g = Matrix::from_vec(1, 3, vec![0.1, -3.0, 0.0]);
    let lr = 1e-3;
    adam.step_with(&mut store, lr, |_| Some(&g));
    // Step 1: m = 0.1 g, v = 0.001 g², m̂ = g, v̂ = g²: Δ = −lr g / (|g| + ε).
    let want = [
        1.0 - lr * 0.1 / (0.1 + 1e-8),
        -2.0 + lr * 3.0 / (3.0 + 1e-8),
        0.5,
    ];
    for (x, w) in store.value(p).as_slice().iter().zip(want) {
        assert!((*x as f64 - w).abs() < 1e-7, "{x} vs {w}");
    }
    // Step 2 with a new gradient, by hand in f64.
    let g2 = Matrix::from_vec(1, 3, vec![0.3, 1.0, 2.0]);
    let before: Vec<f64> = store
        .value(p)
        .as_slice()
        .iter()
        .map(|&v| v as f64)
        .collect();
    adam.step_with(&mut store, lr, |_| Some(&g2));
    for (k, &b) in before.iter().enumerate() {
        let (g1, g2) = (g.as_slice()[k] as f64, g2.as_slice()[k] as f64);
        let m = 0.9 * (0.1 * g1) + 0.1 * g2;
        let v = 0.999 * (0.001 * g1 * g1) + 0.001 * g2 * g2;
        let (mh, vh) = (m / (1.0 - 0.81), v / (1.0 - 0.999f64.powi(2)));
        let want = b - lr * mh / (vh.sqrt() + 1e-8);
        let got = store.value(p).as_slice()[k] as f64;
        assert!(
            (got - want).abs() < 1e-6,
            "step 2, element {k}: {got} vs {want}"
        );
    }
    assert_eq!(adam.steps(), 2);
}

#[test]
fn adam_on_two_shards_equals_adam_on_their_summed_gradient() {
    // Two networks' worth of tensors; the optimizer owns the second group only.
    let fill = |r, c, k: f32| Matrix::from_fn(r, c, |i, j| ((i * c + j) as f32 * k).sin());
    let mut store = ParamStore::new();
    let _other = store.add("other", fill(2, 2, 0.3));
    let w = store.add("net.w", fill(37, 19, 0.7)); // odd sizes: every vector tail
    let b = store.add("net.b", fill(1, 19, 1.3));
    let ids = vec![w, b];
    let g0 = [fill(37, 19, 2.1), fill(1, 19, 0.4)];
    let g1 = [fill(37, 19, -0.9), fill(1, 19, 3.3)];
    let summed: Vec<Matrix> = g0
        .iter()
        .zip(&g1)
        .map(|(a, c)| {
            let v = a
                .as_slice()
                .iter()
                .zip(c.as_slice())
                .map(|(x, y)| x + y)
                .collect();
            Matrix::from_vec(a.rows(), a.cols(), v)
        })
        .collect();
    let mut by_sum = store.clone();
    let mut adam_sum = Adam::new(ids.clone(), &by_sum, AdamConfig::default());
    let mut adam_shards = Adam::new(ids.clone(), &store, AdamConfig::default());
    for step in 0..3 {
        adam_sum.step_with(&mut by_sum, 1e-3, |p| Some(&summed[p.index() - 1]));
        let [slice] = store.split_mut([&ids]);
        adam_shards.step_sharded(slice, 1e-3, |p| {
            let k = p.index() - 1;
            [Some(&g0[k]), Some(&g1[k])]
        });
        assert_eq!(store, by_sum, "step {step}");
    }
    // One shard only (`[g, None]`) is a plain step on `g`.
    let mut plain = store.clone();
    let mut adam_plain = adam_sum.clone();
    adam_plain.step_with(&mut plain, 1e-3, |p| Some(&g0[p.index() - 1]));
    let [slice] = store.split_mut([&ids]);
    adam_shards.step_sharded(slice, 1e-3, |p| [None, Some(&g0[p.index() - 1])]);
    assert_eq!(store, plain);
}

#[test]
#[should_panic(expected = "not this optimizer's parameters")]
fn adam_refuses_a_slice_of_other_parameters() {
    let mut store = ParamStore::new();
    let a = store.add("a", Matrix::zeros(1, 2));
    let b = store.add("b", Matrix::zeros(1, 2));
    let mut adam = Adam::new(vec![a], &store, AdamConfig::default());
    let [slice] = store.split_mut([&[b]]);
    adam.step_sharded(slice, 1e-3, |_| [None, None]);
}

#[test]
fn split_mut_hands_out_disjoint_networks_and_soft_updates_between_them() {
    let mut store = ParamStore::new();
    let src: Vec<_> = (0..2)
        .map(|k| {
            store.add(
                format!("src{k}"),
                Matrix::from_vec(1, 3, vec![1.0, 2.0, 3.0]),
            )
        })
        .collect();
    let dst: Vec<_> = (0..2)
        .map(|k| store.add(format!("dst{k}"), Matrix::zeros(1, 3)))
        .collect();
    let mut by_ids = store.clone();
    by_ids.soft_update(&dst, &src, 0.25);
    let [s, mut d] = store.split_mut([&src, &dst]);
    d.soft_update_from(&s, 0.25);
    assert_eq!(store, by_ids);
    assert_eq!(store.value(dst[1]).as_slice(), &[0.25, 0.5, 0.75]);
}

#[test]
#[should_panic(expected = "overlaps or is out of order")]
fn split_mut_refuses_overlapping_groups() {
    let mut store = ParamStore::new();
    let ids: Vec<_> = (0..3)
        .map(|k| store.add(format!("p{k}"), Matrix::zeros(1, 1)))
        .collect();
    let _ = store.split_mut([&ids[0..2], &ids[1..3]]);
}

#[test]
#[should_panic(expected = "not consecutive")]
fn split_mut_refuses_a_group_with_a_gap() {
    let mut store = ParamStore::new();
    let ids: Vec<_> = (0..3)
        .map(|k| store.add(format!("p{k}"), Matrix::zeros(1, 1)))
        .collect();
    let _ = store.split_mut([&[ids[0], ids[2]]]);
}

#[test]
fn exponential_decay_hits_both_endpoints() {
    let s = ExpDecay {
        start: 1e-3,
        end: 1e-4,
        horizon: 499,
    };
    assert_eq!(s.at(0), 1e-3);
    assert_eq!(s.at(499), 1e-4);
    assert_eq!(s.at(10_000), 1e-4);
    // Geometric: the midpoint is the geometric mean.
    let mid = ExpDecay {
        start: 1e-3,
        end: 1e-4,
        horizon: 2,
    }
    .at(1);
    assert!((mid - (1e-7f64).sqrt()).abs() < 1e-12);
    assert!(s.at(100) < s.at(99));
    assert_eq!(ExpDecay { horizon: 0, ..s }.at(5), 1e-3);
}

#[test]
fn parameter_file_round_trips_bit_exactly_and_rejects_bad_files() {
    let mut rng = StdRng::seed_from_u64(7);
    let mut store = ParamStore::new();
    let mlp = Mlp::new(&mut store, "pi", &[4, 6, 2], Activation::Relu, &mut rng);
    let mut adam = Adam::new(mlp.params(), &store, AdamConfig::default());
    let grads: Vec<Matrix> = mlp
        .params()
        .iter()
        .map(|&p| {
            let (r, c) = store.value(p).shape();
            uniform(&mut rng, r, c, -1.0, 1.0)
        })
        .collect();
    adam.step_with(&mut store, 1e-3, |p| {
        Some(&grads[mlp.params().iter().position(|&q| q == p).unwrap()])
    });
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("params.bin");
    save_params(&path, &store, &[&adam]).unwrap();
    let (store2, opts) = load_params(&path).unwrap();
    assert_eq!(store2, store);
    assert_eq!(opts, vec![adam]);

    let bytes = std::fs::read(&path).unwrap();
    let bad = dir.path().join("bad.bin");
    std::fs::write(&bad, &bytes[..bytes.len() / 2]).unwrap();
    let e = load_params(&bad).unwrap_err();
    assert!(matches!(e, NnError::Corrupt { .. }), "{e}");
    assert!(e.to_string().contains("bad.bin"), "{e}");
    let mut flipped = bytes.clone();
    flipped[40] ^= 1;
    std::fs::write(&bad, &flipped).unwrap();
    assert!(load_params(&bad)
        .unwrap_err()
        .to_string()
        .contains("checksum"));
    let mut newer = bytes.clone();
    newer[8] = 9;
    std::fs::write(&bad, &newer).unwrap();
    assert!(matches!(
        load_params(&bad),
        Err(NnError::UnsupportedVersion {
            found: 9,
            supported: 1,
            ..
        })
    ));
    std::fs::write(&bad, b"{\"json\": true}").unwrap();
    assert!(matches!(
        load_params(&bad),
        Err(NnError::NotThisFormat { .. })
    ));
}
