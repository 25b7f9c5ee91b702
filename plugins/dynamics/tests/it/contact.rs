//! The contact problem against clarabel (an interior-point QP solver) at random frames, and the
//! zero-phase filter against SciPy's `sosfiltfilt`.

use std::io::Write;
use std::process::{Command, Stdio};

use bip_dynamics::contact::{ContactConfig, ContactSolver, FrameDynamics, N_EDGES};
use bip_dynamics::filter::Butterworth;
use bip_dynamics::rnea::NV;
use bip_model::{Model, standing};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// ½ βᵀHβ − gᵀβ.
fn objective(h: &[[f64; N_EDGES]; N_EDGES], g: &[f64; N_EDGES], x: &[f64]) -> f64 {
    (0..N_EDGES)
        .map(|i| x[i] * (0.5 * (0..N_EDGES).map(|k| h[i][k] * x[k]).sum::<f64>() - g[i]))
        .sum()
}

#[test]
fn nnls_finds_the_optimum_clarabel_finds() {
    let model = Model::bip2000();
    let mut solver = ContactSolver::new(&model, ContactConfig::default()).expect("corners");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut out = FrameDynamics::default();
    let mut compared = 0;
    for _ in 0..100 {
        // Near standing, one foot sometimes lifted or tilted; random accelerations.
        let mut q = standing();
        let mut qdd = [0.0; NV];
        for i in 0..15 {
            q[i] = rng.random_range(-0.05..0.05);
            qdd[i] = rng.random_range(-10.0..10.0);
        }
        for v in qdd.iter_mut().skip(15) {
            *v = rng.random_range(-3.0..3.0);
        }
        solver.solve(&model, &q, &[0.0; NV], &qdd, &mut out);
        let problem = solver.last_problem();
        let (h, g) = problem.normal_equations();
        let (h, g, allowed, beta) = (&h, &g, &problem.allowed, &problem.beta);
        let idx: Vec<usize> = (0..N_EDGES).filter(|&i| allowed[i]).collect();
        let n = idx.len();
        if n == 0 {
            continue;
        }
        let p: Vec<Vec<f64>> = (0..n)
            .map(|r| {
                (0..n)
                    .map(|k| if k >= r { h[idx[r]][idx[k]] } else { 0.0 })
                    .collect()
            })
            .collect();
        let a: Vec<Vec<f64>> = (0..n)
            .map(|r| (0..n).map(|k| if r == k { -1.0 } else { 0.0 }).collect())
            .collect();
        let lin: Vec<f64> = idx.iter().map(|&i| -g[i]).collect();
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(1e-12)
            .tol_gap_rel(1e-12)
            .build()
            .expect("settings");
        let mut qp = DefaultSolver::new(
            &CscMatrix::from(&p),
            &lin,
            &CscMatrix::from(&a),
            &vec![0.0; n],
            &[NonnegativeConeT(n)],
            settings,
        )
        .expect("a valid QP");
        qp.solve();
        let mut theirs = [0.0; N_EDGES];
        for (k, &i) in idx.iter().enumerate() {
            theirs[i] = qp.solution.x[k].max(0.0);
        }
        let (ours, best) = (objective(h, g, beta), objective(h, g, &theirs));
        assert!(
            ours <= best + 1e-7 * best.abs().max(1.0),
            "NNLS objective {ours} above clarabel's {best}"
        );
        compared += 1;
    }
    assert!(compared >= 80, "{compared}");
}

#[test]
fn butterworth_matches_scipy_sosfiltfilt() {
    if !bip_testkit::python(&["scipy", "numpy"]) {
        return;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    for (fs, fc, n) in [(600.0, 6.0, 3000), (100.0, 6.0, 300), (120.0, 10.0, 40)] {
        let x: Vec<f64> = (0..n)
            .map(|i| (i as f64 / fs * 3.0).sin() + rng.random_range(-0.1..0.1))
            .collect();
        let f = Butterworth::new(fc, fs).expect("a valid cutoff");
        let pad = f.pad().min(n - 1);
        let code = format!(
            "import json, sys, numpy as np\nfrom scipy.signal import butter, sosfiltfilt\n\
             x = np.array(json.load(sys.stdin))\n\
             sos = butter(4, {fc}, fs={fs}, output='sos')\n\
             json.dump(sosfiltfilt(sos, x, padlen={pad}).tolist(), sys.stdout)"
        );
        let mut child = Command::new("python3")
            .args(["-c", &code])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("run python3");
        child
            .stdin
            .take()
            .expect("stdin")
            .write_all(serde_json::to_string(&x).expect("json").as_bytes())
            .expect("send the signal");
        let out = child.wait_with_output().expect("python3 finishes");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let theirs: Vec<f64> = serde_json::from_slice(&out.stdout).expect("oracle JSON");
        let mut ours = x.clone();
        f.filtfilt(&mut ours, &mut Vec::new());
        let err = ours
            .iter()
            .zip(&theirs)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            err < 1e-9,
            "fs {fs}, fc {fc}, n {n}: differs from SciPy by {err}"
        );
    }
}
