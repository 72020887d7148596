//! A small bounded Levenberg-Marquardt solver over a fixed number of parameters.
//!
//! The problem supplies the normal equations `J^T J`, `J^T r` (accumulated point by point,
//! no Jacobian matrix is stored), box bounds on its coordinates and a step that applies
//! and projects an increment (a rotation increment may be re-based there). Bounds are
//! handled by projection plus an active set: a coordinate on a bound whose descent
//! direction points out of the box is frozen for that iteration.

use nalgebra::{SMatrix, SVector};

/// A least-squares problem `min sum r_i^2` for the solver.
pub(crate) trait LeastSquares<const N: usize> {
    /// The iterate (parameters, plus whatever a re-based parametrisation keeps).
    type State: Clone;

    /// Fills `jtj` and `jtr` at `state` and returns `sum r_i^2`; `None` when anything is
    /// not finite.
    fn normal_equations(
        &self,
        state: &Self::State,
        jtj: &mut SMatrix<f64, N, N>,
        jtr: &mut SVector<f64, N>,
    ) -> Option<f64>;

    /// The bounded coordinates of `state` (an unbounded increment reads 0).
    fn coordinates(&self, state: &Self::State) -> SVector<f64, N>;

    /// Lower and upper bounds of the coordinates (infinite where free).
    fn bounds(&self) -> (&SVector<f64, N>, &SVector<f64, N>);

    /// `state` moved by `delta`, projected into the bounds.
    fn step(&self, state: &Self::State, delta: &SVector<f64, N>) -> Self::State;
}

/// Stopping rules.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Settings {
    /// Converged when an accepted step lowers the cost by less than this fraction.
    pub(crate) cost_tolerance: f64,
    /// Converged when no step component exceeds this (parameter units).
    pub(crate) step_tolerance: f64,
}

/// What the solver ends with.
#[derive(Debug, Clone)]
pub(crate) struct Outcome<S> {
    /// The last accepted iterate.
    pub(crate) state: S,
    /// `sum r_i^2` there.
    pub(crate) cost: f64,
    /// Iterations run.
    pub(crate) iterations: usize,
    /// Whether a stopping rule was met before the iteration limit.
    pub(crate) converged: bool,
}

/// Damping limits: past the upper one no step can lower the cost any more (a stationary
/// point at machine precision).
const LAMBDA_MIN: f64 = 1e-12;
const LAMBDA_MAX: f64 = 1e12;

/// A Levenberg-Marquardt run that can be advanced in stages (a few iterations of every
/// start, then the best ones to convergence).
#[derive(Debug, Clone)]
pub(crate) struct Run<S, const N: usize> {
    state: S,
    cost: f64,
    jtj: SMatrix<f64, N, N>,
    jtr: SVector<f64, N>,
    lambda: f64,
    iterations: usize,
    /// Whether a stopping rule was met.
    stopped: bool,
}

impl<S: Clone, const N: usize> Run<S, N> {
    /// A run from `start`; `None` when the start itself is not finite.
    pub(crate) fn new<P: LeastSquares<N, State = S>>(problem: &P, start: S) -> Option<Self> {
        let mut jtj = SMatrix::<f64, N, N>::zeros();
        let mut jtr = SVector::<f64, N>::zeros();
        let cost = problem.normal_equations(&start, &mut jtj, &mut jtr)?;
        Some(Self {
            state: start,
            cost,
            jtj,
            jtr,
            lambda: 1e-3,
            iterations: 0,
            stopped: false,
        })
    }

    /// `sum r_i^2` at the current iterate.
    pub(crate) fn cost(&self) -> f64 {
        self.cost
    }

    /// Iterates until a stopping rule is met or `until` iterations have run in all.
    pub(crate) fn advance<P: LeastSquares<N, State = S>>(
        &mut self,
        problem: &P,
        settings: &Settings,
        until: usize,
    ) {
        let (lower, upper) = problem.bounds();
        let mut trial_jtj = self.jtj;
        let mut trial_jtr = self.jtr;
        while !self.stopped && self.iterations < until {
            self.iterations += 1;
            let (jtj, jtr) = (&self.jtj, &self.jtr);
            let x = problem.coordinates(&self.state);
            let mut free = [true; N];
            for i in 0..N {
                let span = 1e-12 * (1.0 + x[i].abs());
                let at_lower = x[i] <= lower[i] + span && jtr[i] > 0.0;
                let at_upper = x[i] >= upper[i] - span && jtr[i] < 0.0;
                free[i] = !(at_lower || at_upper);
            }
            if (0..N).all(|i| !free[i] || jtr[i] == 0.0) {
                self.stopped = true;
                break;
            }
            let mut system = *jtj;
            let mut rhs = -jtr;
            let floor = 1e-12 * (1.0 + jtj.diagonal().amax());
            for i in 0..N {
                system[(i, i)] += self.lambda * jtj[(i, i)].max(floor);
            }
            for i in (0..N).filter(|&i| !free[i]) {
                system.row_mut(i).fill(0.0);
                system.column_mut(i).fill(0.0);
                system[(i, i)] = 1.0;
                rhs[i] = 0.0;
            }
            let Some(delta) = system.cholesky().map(|c| c.solve(&rhs)) else {
                self.lambda *= 10.0;
                self.stopped = self.lambda > LAMBDA_MAX;
                continue;
            };
            let trial = problem.step(&self.state, &delta);
            match problem.normal_equations(&trial, &mut trial_jtj, &mut trial_jtr) {
                Some(trial_cost) if trial_cost < self.cost => {
                    let reduction = (self.cost - trial_cost) / self.cost.max(f64::MIN_POSITIVE);
                    let moved = (problem.coordinates(&trial) - x).amax().max(
                        // An unbounded (re-based) increment reads 0 in both; use its size.
                        (0..N)
                            .filter(|&i| lower[i].is_infinite() && upper[i].is_infinite())
                            .map(|i| delta[i].abs())
                            .fold(0.0, f64::max),
                    );
                    self.state = trial;
                    self.cost = trial_cost;
                    std::mem::swap(&mut self.jtj, &mut trial_jtj);
                    std::mem::swap(&mut self.jtr, &mut trial_jtr);
                    self.lambda = (self.lambda / 3.0).max(LAMBDA_MIN);
                    self.stopped =
                        reduction < settings.cost_tolerance || moved < settings.step_tolerance;
                }
                _ => {
                    self.lambda *= 4.0;
                    self.stopped = self.lambda > LAMBDA_MAX;
                }
            }
        }
    }

    /// The outcome so far.
    pub(crate) fn outcome(self) -> Outcome<S> {
        Outcome {
            state: self.state,
            cost: self.cost,
            iterations: self.iterations,
            converged: self.stopped,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock as residuals (10 (y - x^2), 1 - x), with x bounded to [-2, 0.5].
    struct Rosenbrock {
        lower: SVector<f64, 2>,
        upper: SVector<f64, 2>,
    }

    impl LeastSquares<2> for Rosenbrock {
        type State = SVector<f64, 2>;
        fn normal_equations(
            &self,
            s: &Self::State,
            jtj: &mut SMatrix<f64, 2, 2>,
            jtr: &mut SVector<f64, 2>,
        ) -> Option<f64> {
            let r = SVector::<f64, 2>::new(10.0 * (s[1] - s[0] * s[0]), 1.0 - s[0]);
            let j = SMatrix::<f64, 2, 2>::new(-20.0 * s[0], 10.0, -1.0, 0.0);
            *jtj = j.transpose() * j;
            *jtr = j.transpose() * r;
            Some(r.norm_squared())
        }
        fn coordinates(&self, s: &Self::State) -> SVector<f64, 2> {
            *s
        }
        fn bounds(&self) -> (&SVector<f64, 2>, &SVector<f64, 2>) {
            (&self.lower, &self.upper)
        }
        fn step(&self, s: &Self::State, d: &SVector<f64, 2>) -> Self::State {
            (s + d).sup(&self.lower).inf(&self.upper)
        }
    }

    #[test]
    fn bounded_rosenbrock_ends_on_the_bound() {
        let p = Rosenbrock {
            lower: SVector::<f64, 2>::new(-2.0, -10.0),
            upper: SVector::<f64, 2>::new(0.5, 10.0),
        };
        let settings = Settings {
            cost_tolerance: 1e-14,
            step_tolerance: 1e-12,
        };
        let mut run = Run::new(&p, SVector::<f64, 2>::new(-1.2, 1.0)).unwrap();
        run.advance(&p, &settings, 200);
        let out = run.outcome();
        assert!(out.converged);
        assert!((out.state[0] - 0.5).abs() < 1e-9, "{:?}", out.state);
        assert!((out.state[1] - 0.25).abs() < 1e-6, "{:?}", out.state);
        assert!((out.cost - 0.25).abs() < 1e-9);
    }
}
