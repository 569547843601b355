//! Back ends agree with each other to 1e-12 relative (Euclidean norm for x,
//! Frobenius for P) on the same problem, through both Jacobian and both
//! measurement declarations, after every predict and update.

mod common;

use common::{FORMS, MEAS, MeasKind, build, rel_mat, rel_vec};
use ekf::samples::{JacobianForm, mesh_sized_problem, simulate};
use ekf::{Backend, DenseFaer, DenseNalgebra, StepStatus, StructuredFaer, StructuredNalgebra};
use nalgebra::{DMatrix, DVector};

const TOL: f64 = 1e-12;

type Trace = Vec<(DVector<f64>, DMatrix<f64>, f64)>;

fn trace<B: Backend + Default>(elements: usize, form: JacobianForm, kind: MeasKind, steps: usize) -> Trace {
    let problem = mesh_sized_problem(elements, JacobianForm::Dense, 100 + elements as u64);
    let (_, zs) = simulate(&problem, steps, 200 + elements as u64);
    let mut filter = build::<B>(&problem, form, kind);
    let mut out = Vec::new();
    for z in &zs {
        filter.predict().unwrap();
        out.push((filter.state().clone(), filter.covariance().clone(), f64::NAN));
        let StepStatus::Updated { nis } = filter.update(z).unwrap() else {
            panic!()
        };
        out.push((filter.state().clone(), filter.covariance().clone(), nis));
    }
    out
}

fn compare(name: &str, got: &Trace, want: &Trace) -> (f64, f64) {
    let (mut wx, mut wp) = (0.0f64, 0.0f64);
    for (i, ((x, p, nis), (xr, pr, nisr))) in got.iter().zip(want).enumerate() {
        let (ex, ep) = (rel_vec(x, xr), rel_mat(p, pr));
        assert!(ex <= TOL && ep <= TOL, "{name}: half-step {i}: x {ex:e}, P {ep:e}");
        if nis.is_finite() {
            assert!(
                (nis - nisr).abs() <= TOL * nisr,
                "{name}: half-step {i}: nis {nis} vs {nisr}"
            );
        }
        wx = wx.max(ex);
        wp = wp.max(ep);
    }
    (wx, wp)
}

fn agree(elements: usize, steps: usize) {
    let reference = trace::<DenseNalgebra>(elements, JacobianForm::Dense, MeasKind::DenseH, steps);
    for form in FORMS {
        for kind in MEAS {
            for (name, t) in [
                ("dense-nalgebra", trace::<DenseNalgebra>(elements, form, kind, steps)),
                ("dense-faer", trace::<DenseFaer>(elements, form, kind, steps)),
                ("structured-faer", trace::<StructuredFaer>(elements, form, kind, steps)),
                (
                    "structured-nalgebra",
                    trace::<StructuredNalgebra>(elements, form, kind, steps),
                ),
            ] {
                let label = format!("{name} {form:?} {kind:?} ({elements} elements)");
                let (wx, wp) = compare(&label, &t, &reference);
                println!("{label}: worst x {wx:.1e}, P {wp:.1e}");
            }
        }
    }
}

#[test]
fn backends_agree_on_8_element_problem() {
    agree(8, 40);
}

#[test]
fn backends_agree_on_32_element_problem() {
    agree(32, 10);
}
