//! Independent cross-check: one predict + update on a fixed 74-state,
//! 4-measurement problem agrees with filterpy 2.0.0's `ExtendedKalmanFilter`
//! to 1e-10 relative, in x and P, on every back end. The data and how it was
//! made: `tests/data/README.md`.

use std::collections::HashMap;

use ekf::samples::{BilinearProcess, Coupling, JacobianForm};
use ekf::{
    Backend, DenseFaer, DenseNalgebra, Ekf, FilterSetup, LinearMeasurement, MeasurementModel, SelectionMeasurement,
    StepStatus, StructuredFaer, StructuredNalgebra,
};
use nalgebra::{DMatrix, DVector};

const TOL: f64 = 1e-10;

#[derive(Debug)]
enum Record {
    Scalar(f64),
    Indices(Vec<usize>),
    Vector(DVector<f64>),
    Matrix(DMatrix<f64>),
}

struct Reference(HashMap<String, Record>);

impl Reference {
    fn load() -> Self {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/filterpy_ekf_74.txt");
        let text = std::fs::read_to_string(path).expect("reference data file");
        let mut tokens = text
            .lines()
            .filter(|l| !l.starts_with('#'))
            .flat_map(str::split_whitespace);
        let mut map = HashMap::new();
        while let Some(kind) = tokens.next() {
            let mut next = || tokens.next().expect("truncated reference file");
            let name = next().to_string();
            let num = |t: &str| t.parse::<f64>().expect("float");
            let int = |t: &str| t.parse::<usize>().expect("integer");
            let record = match kind {
                "scalar" => Record::Scalar(num(next())),
                "indices" => {
                    let k = int(next());
                    Record::Indices((0..k).map(|_| int(next())).collect())
                }
                "vector" => {
                    let n = int(next());
                    Record::Vector(DVector::from_iterator(n, (0..n).map(|_| num(next()))))
                }
                "matrix" => {
                    let (r, c) = (int(next()), int(next()));
                    let values: Vec<f64> = (0..r * c).map(|_| num(next())).collect();
                    Record::Matrix(DMatrix::from_row_slice(r, c, &values))
                }
                other => panic!("unknown record kind {other}"),
            };
            map.insert(name, record);
        }
        Reference(map)
    }

    fn scalar(&self, name: &str) -> f64 {
        match &self.0[name] {
            Record::Scalar(v) => *v,
            r => panic!("{name} is {r:?}"),
        }
    }
    fn indices(&self, name: &str) -> Vec<usize> {
        match &self.0[name] {
            Record::Indices(v) => v.clone(),
            r => panic!("{name} is {r:?}"),
        }
    }
    fn vector(&self, name: &str) -> DVector<f64> {
        match &self.0[name] {
            Record::Vector(v) => v.clone(),
            r => panic!("{name} is {r:?}"),
        }
    }
    fn matrix(&self, name: &str) -> DMatrix<f64> {
        match &self.0[name] {
            Record::Matrix(v) => v.clone(),
            r => panic!("{name} is {r:?}"),
        }
    }

    fn process(&self, form: JacobianForm) -> BilinearProcess {
        let g = self.matrix("coupling_directions");
        let gain = self.scalar("gain");
        let couplings = self
            .indices("coupling_i")
            .into_iter()
            .zip(self.indices("coupling_j"))
            .enumerate()
            .map(|(c, (i, j))| Coupling {
                direction: g.column(c).into_owned(),
                gain,
                i,
                j,
            })
            .collect();
        BilinearProcess::new(self.matrix("F0"), couplings, form)
    }

    fn setup(&self) -> FilterSetup {
        FilterSetup {
            x0: self.vector("x0"),
            p0: self.matrix("P0"),
            q: self.matrix("Q"),
            r: self.matrix("R"),
        }
    }
}

fn rel_vec(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

fn rel_mat(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

fn crosscheck<B: Backend + Default, M: MeasurementModel>(
    reference: &Reference,
    form: JacobianForm,
    measurement: M,
) -> f64 {
    let mut filter = Ekf::new(reference.process(form), measurement, reference.setup(), B::default())
        .expect("valid reference problem");
    let name = filter.backend_name();
    assert_eq!(filter.predict().unwrap(), StepStatus::Predicted);
    let mut worst = 0.0f64;
    let mut check = |what: &str, err: f64| {
        assert!(err <= TOL, "{name} {form:?}: {what} differs from filterpy by {err:e}");
        worst = worst.max(err);
    };
    check("x_prior", rel_vec(filter.state(), &reference.vector("x_prior")));
    check("P_prior", rel_mat(filter.covariance(), &reference.matrix("P_prior")));
    let z = reference.vector("z");
    let status = filter.update(z.as_slice()).unwrap();
    let StepStatus::Updated { nis } = status else {
        panic!("{name}: update did not complete: {status:?}");
    };
    check(
        "innovation",
        rel_vec(filter.innovation().unwrap(), &reference.vector("innovation")),
    );
    check(
        "S",
        rel_mat(filter.innovation_covariance().unwrap(), &reference.matrix("S")),
    );
    check("nis", (nis - reference.scalar("nis")).abs() / reference.scalar("nis"));
    check("x_post", rel_vec(filter.state(), &reference.vector("x_post")));
    check("P_post", rel_mat(filter.covariance(), &reference.matrix("P_post")));
    worst
}

fn run_all<B: Backend + Default>() {
    let reference = Reference::load();
    let measured = reference.indices("measured");
    assert_eq!(measured, vec![4, 5, 28, 29]);
    let n = reference.vector("x0").len();
    assert_eq!(n, 74);
    for form in [JacobianForm::Dense, JacobianForm::BasePlusColumns] {
        let worst_sel = crosscheck::<B, _>(&reference, form, SelectionMeasurement::new(n, measured.clone()));
        let worst_lin = crosscheck::<B, _>(&reference, form, LinearMeasurement::from_selection(n, &measured));
        println!(
            "{}: {form:?}: worst relative difference to filterpy {worst_sel:.2e} (selection), {worst_lin:.2e} (dense H)",
            B::default().name()
        );
    }
}

#[test]
fn dense_nalgebra_matches_filterpy() {
    run_all::<DenseNalgebra>();
}

#[test]
fn dense_faer_matches_filterpy() {
    run_all::<DenseFaer>();
}

#[test]
fn structured_faer_matches_filterpy() {
    run_all::<StructuredFaer>();
}

#[test]
fn structured_nalgebra_matches_filterpy() {
    run_all::<StructuredNalgebra>();
}

/// The check can fail: dropping the Jacobian correction (using `F0` alone
/// for the covariance) moves `P_prior` far outside the tolerance.
#[test]
fn crosscheck_detects_a_wrong_jacobian() {
    let reference = Reference::load();
    let f0_only = BilinearProcess::new(reference.matrix("F0"), vec![], JacobianForm::Dense);
    let n = 74;
    let mut filter = Ekf::new(
        f0_only,
        SelectionMeasurement::new(n, reference.indices("measured")),
        reference.setup(),
        DenseNalgebra::default(),
    )
    .unwrap();
    filter.predict().unwrap();
    let err = rel_mat(filter.covariance(), &reference.matrix("P_prior"));
    assert!(err > 1e-4, "a wrong Jacobian went unnoticed: {err:e}");
}
