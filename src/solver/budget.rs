//! The run budget: what one run may spend (integrator steps, wall-clock time, events,
//! series rows, field-frame cells, result bytes). Checked before a run by validation (from
//! estimates; a non-finite estimate is over budget) and enforced during it: a run past a
//! limit stops with [`SolverError::OverBudget`] naming the limit. The limits themselves
//! ([`RunBudget`]) are part of the case's validation budget, so they live in `case`.

use super::SolverError;
pub use crate::case::RunBudget;
use std::time::{Duration, Instant};

impl RunBudget {
    fn over(&self, limit: &'static str, detail: String) -> SolverError {
        SolverError::OverBudget { limit, detail }
    }
}

/// A run's spending against its budget, kept by the driver.
pub struct Meter<'a> {
    budget: &'a RunBudget,
    started: Instant,
    deadline: Duration,
    steps: u64,
    frame_cells: u64,
}

impl<'a> Meter<'a> {
    pub fn new(budget: &'a RunBudget) -> Meter<'a> {
        let secs = budget.max_wall_seconds;
        let deadline = if secs.is_finite() && secs > 0.0 {
            Duration::from_secs_f64(secs.min(1e9))
        } else {
            Duration::ZERO
        };
        Meter {
            budget,
            started: Instant::now(),
            deadline,
            steps: 0,
            frame_cells: 0,
        }
    }

    /// Steps counted so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Continue the count of a run this one resumes (see [`super::driver::SwitchState`]).
    pub fn resume_steps(&mut self, steps: u64) {
        self.steps = steps;
    }

    /// Count one step at simulated time `t`; fails past `max_steps`, or (checked every
    /// 256 steps) past `max_wall_seconds`.
    pub fn step(&mut self, t: f64) -> Result<(), SolverError> {
        self.steps += 1;
        if self.steps > self.budget.max_steps {
            return Err(self.budget.over(
                "max_steps",
                format!(
                    "more than {} integrator steps by t = {t:.6e} s",
                    self.budget.max_steps
                ),
            ));
        }
        if self.steps % 256 == 0 {
            self.check_clock(t)?;
        }
        Ok(())
    }

    /// Fails past `max_wall_seconds`.
    pub fn check_clock(&self, t: f64) -> Result<(), SolverError> {
        let elapsed = self.started.elapsed();
        if elapsed > self.deadline {
            return Err(self.budget.over(
                "max_wall_seconds",
                format!(
                    "ran {:.1} s of wall-clock time (limit {} s) and reached only t = {t:.6e} s",
                    elapsed.as_secs_f64(),
                    self.budget.max_wall_seconds
                ),
            ));
        }
        Ok(())
    }

    /// Whether one more series row fits; fails when the series would exceed
    /// `max_series_samples`.
    pub fn series_row(&self, rows: usize, t: f64) -> Result<(), SolverError> {
        if rows >= self.budget.max_series_samples {
            return Err(self.budget.over(
                "max_series_samples",
                format!(
                    "the time series reached {rows} rows at t = {t:.6e} s (limit {})",
                    self.budget.max_series_samples
                ),
            ));
        }
        Ok(())
    }

    /// Whether one more event fits.
    pub fn event(&self, events: usize, t: f64) -> Result<(), SolverError> {
        if events > self.budget.max_events {
            return Err(self.budget.over(
                "max_events",
                format!(
                    "{events} control events by t = {t:.6e} s (limit {})",
                    self.budget.max_events
                ),
            ));
        }
        Ok(())
    }

    /// Count a field frame of `cells` cells; fails past `max_frame_cells`.
    pub fn frame(&mut self, cells: u64, t: f64) -> Result<(), SolverError> {
        self.frame_cells += cells;
        if self.frame_cells > self.budget.max_frame_cells {
            return Err(self.budget.over(
                "max_frame_cells",
                format!(
                    "the field frames reached {} cells at t = {t:.6e} s (limit {})",
                    self.frame_cells, self.budget.max_frame_cells
                ),
            ));
        }
        Ok(())
    }
}

/// Fails when a serialised result of `bytes` exceeds `max_result_bytes`.
pub fn check_result_bytes(budget: &RunBudget, bytes: u64) -> Result<(), SolverError> {
    if bytes > budget.max_result_bytes {
        return Err(budget.over(
            "max_result_bytes",
            format!(
                "the result serialises to more than {bytes} bytes (limit {})",
                budget.max_result_bytes
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_past_the_limit_fail_naming_it() {
        let budget = RunBudget {
            max_steps: 10,
            ..RunBudget::default()
        };
        let mut meter = Meter::new(&budget);
        for _ in 0..10 {
            meter.step(0.0).unwrap();
        }
        let err = meter.step(1e-3).unwrap_err();
        assert!(err.to_string().contains("max_steps"), "{err}");
    }

    #[test]
    fn clock_past_the_limit_fails_naming_it() {
        let budget = RunBudget {
            max_wall_seconds: 0.0,
            ..RunBudget::default()
        };
        let meter = Meter::new(&budget);
        std::thread::sleep(Duration::from_millis(2));
        let err = meter.check_clock(0.5).unwrap_err();
        assert!(err.to_string().contains("max_wall_seconds"), "{err}");
    }

    #[test]
    fn rows_frames_and_bytes_are_capped() {
        let budget = RunBudget {
            max_series_samples: 3,
            max_frame_cells: 100,
            max_result_bytes: 1000,
            ..RunBudget::default()
        };
        let mut meter = Meter::new(&budget);
        assert!(meter.series_row(2, 0.0).is_ok());
        assert!(meter.series_row(3, 0.0).is_err());
        assert!(meter.frame(60, 0.0).is_ok());
        let err = meter.frame(60, 0.1).unwrap_err();
        assert!(err.to_string().contains("max_frame_cells"), "{err}");
        assert!(check_result_bytes(&budget, 1000).is_ok());
        assert!(check_result_bytes(&budget, 1001).is_err());
    }
}
