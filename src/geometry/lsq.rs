//! Nonlinear least squares through the `levenberg-marquardt` crate. Problems are given as a
//! residual function of a parameter vector; the Jacobian is taken by central differences (the
//! problems here are small: a point, a pose, or a few hundred bundle parameters).

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra_lm::{storage::Owned, DMatrix, DVector, Dyn};

/// Outcome of a minimisation.
#[derive(Debug, Clone)]
pub struct Solution {
    pub params: Vec<f64>,
    /// Sum of squared residuals at the solution.
    pub cost: f64,
    pub evaluations: usize,
    pub converged: bool,
}

struct Problem<'a, F: Fn(&[f64], &mut Vec<f64>)> {
    residual_fn: &'a F,
    params: DVector<f64>,
    n_residuals: usize,
    steps: Vec<f64>,
}

impl<F: Fn(&[f64], &mut Vec<f64>)> Problem<'_, F> {
    fn eval(&self, params: &[f64]) -> Vec<f64> {
        let mut r = Vec::with_capacity(self.n_residuals);
        (self.residual_fn)(params, &mut r);
        r
    }
}

impl<F: Fn(&[f64], &mut Vec<f64>)> LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_, F> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.params.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.params.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let r = self.eval(self.params.as_slice());
        if r.len() != self.n_residuals || r.iter().any(|v| !v.is_finite()) {
            return None;
        }
        Some(DVector::from_vec(r))
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        numeric_jacobian(self.residual_fn, self.params.as_slice(), &self.steps, self.n_residuals)
    }
}

/// The Jacobian of `residual_fn` at `params` by central differences (step `steps[j]·(1 + |xⱼ|)`
/// for parameter j); `None` when a call gives other than `n_residuals` values or any entry is
/// not finite.
pub fn numeric_jacobian<F>(residual_fn: &F, params: &[f64], steps: &[f64], n_residuals: usize) -> Option<DMatrix<f64>>
where
    F: Fn(&[f64], &mut Vec<f64>) + ?Sized,
{
    let eval = |x: &[f64]| {
        let mut r = Vec::with_capacity(n_residuals);
        residual_fn(x, &mut r);
        r
    };
    let n = params.len();
    let mut jac = DMatrix::zeros(n_residuals, n);
    let mut p = params.to_vec();
    for j in 0..n {
        let h = steps[j] * (1.0 + p[j].abs());
        let orig = p[j];
        p[j] = orig + h;
        let plus = eval(&p);
        p[j] = orig - h;
        let minus = eval(&p);
        p[j] = orig;
        if plus.len() != n_residuals || minus.len() != n_residuals {
            return None;
        }
        for i in 0..n_residuals {
            jac[(i, j)] = (plus[i] - minus[i]) / (2.0 * h);
        }
    }
    jac.iter().all(|v| v.is_finite()).then_some(jac)
}

/// Minimises the sum of squares of `residual_fn(params)` from `initial`. `residual_fn` must push
/// the same number of residuals on every call. `max_iterations` bounds the work (patience).
pub fn minimize<F>(initial: &[f64], residual_fn: F, max_iterations: usize) -> Solution
where
    F: Fn(&[f64], &mut Vec<f64>),
{
    let mut probe = Vec::new();
    residual_fn(initial, &mut probe);
    let problem = Problem {
        residual_fn: &residual_fn,
        params: DVector::from_column_slice(initial),
        n_residuals: probe.len(),
        steps: vec![1e-6; initial.len()],
    };
    if probe.is_empty() || initial.is_empty() || probe.len() < initial.len() {
        let cost = probe.iter().map(|r| r * r).sum();
        return Solution { params: initial.to_vec(), cost, evaluations: 1, converged: false };
    }
    let (problem, report) = LevenbergMarquardt::new()
        .with_patience(max_iterations.max(1))
        .with_ftol(1e-12)
        .with_xtol(1e-12)
        .minimize(problem);
    let params = problem.params.as_slice().to_vec();
    let cost: f64 = problem.eval(&params).iter().map(|r| r * r).sum();
    Solution { params, cost, evaluations: report.number_of_evaluations, converged: report.termination.was_successful() }
}
