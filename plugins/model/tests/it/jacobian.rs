//! The analytic Jacobian of all 25 tags against central finite differences.

use bip_model::{BodyPoint, Model, NQ};
use nalgebra::{Point3, Vector3};

use crate::common::{random_q, rng};

#[test]
fn jacobian_matches_central_differences_at_100_postures() {
    let model = Model::bip2000();
    let mut data = model.new_data();
    let mut pts: Vec<BodyPoint> = (0..model.n_tags()).map(|t| model.tag_point(t)).collect();
    // A user marker with a constant offset on the right shank, too.
    pts.push(BodyPoint::fixed(10, Vector3::new(0.1, -0.02, 0.05)));
    let m = pts.len();
    let mut pos = vec![Point3::origin(); m];
    let mut jac = vec![[0.0; NQ]; 3 * m];
    let (mut plus, mut minus) = (vec![Point3::origin(); m], vec![Point3::origin(); m]);
    let mut scratch = vec![[0.0; NQ]; 3 * m];
    let mut rng = rng(7);
    let h = 1e-6;
    let mut worst = 0.0f64;
    for _ in 0..100 {
        let q = random_q(&mut rng);
        model.forward_kinematics(&mut data, &q);
        model.points_jacobian(&data, &q, &pts, &mut pos, &mut jac);
        for k in 0..NQ {
            let mut qp = q;
            qp[k] += h;
            model.forward_kinematics(&mut data, &qp);
            model.points_jacobian(&data, &qp, &pts, &mut plus, &mut scratch);
            let mut qm = q;
            qm[k] -= h;
            model.forward_kinematics(&mut data, &qm);
            model.points_jacobian(&data, &qm, &pts, &mut minus, &mut scratch);
            // Column k, all points: relative error against the column's scale.
            let fd: Vec<f64> = (0..3 * m)
                .map(|r| (plus[r / 3][r % 3] - minus[r / 3][r % 3]) / (2.0 * h))
                .collect();
            let scale = fd.iter().map(|v| v.abs()).fold(1e-3, f64::max);
            for (r, want) in fd.iter().enumerate() {
                let err = (jac[r][k] - want).abs() / scale;
                worst = worst.max(err);
                assert!(
                    err <= 1e-6,
                    "column {k} row {r}: analytic {} vs FD {want}",
                    jac[r][k]
                );
            }
        }
    }
    assert!(worst <= 1e-6);
}

#[test]
fn jacobian_of_some_points_is_theirs_and_leaves_the_others() {
    let model = Model::bip2000();
    let mut data = model.new_data();
    let pts: Vec<BodyPoint> = (0..model.n_tags()).map(|t| model.tag_point(t)).collect();
    let m = pts.len();
    let q = random_q(&mut rng(11));
    model.forward_kinematics(&mut data, &q);
    let (mut pos, mut jac) = (vec![Point3::origin(); m], vec![[0.0; NQ]; 3 * m]);
    model.points_jacobian(&data, &q, &pts, &mut pos, &mut jac);
    let (mut some_pos, mut some_jac) =
        (vec![Point3::new(9.0, 9.0, 9.0); m], vec![[7.0; NQ]; 3 * m]);
    let wanted = |i: usize| i % 3 != 1;
    model.points_jacobian_where(&data, &q, &pts, wanted, &mut some_pos, &mut some_jac);
    for i in 0..m {
        if wanted(i) {
            assert_eq!(some_pos[i], pos[i]);
            assert_eq!(some_jac[3 * i..3 * i + 3], jac[3 * i..3 * i + 3]);
        } else {
            assert_eq!(some_pos[i], Point3::new(9.0, 9.0, 9.0));
            assert!(
                some_jac[3 * i..3 * i + 3]
                    .iter()
                    .flatten()
                    .all(|v| *v == 7.0)
            );
        }
    }
}
