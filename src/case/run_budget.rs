//! The run budget's limits: what one run may spend (integrator steps, wall-clock time,
//! events, series rows, field-frame cells, result bytes). Part of the case's validation
//! budget ([`super::Budget`]); the solver enforces them during a run
//! (`solver::budget`).

use serde::{Deserialize, Serialize};

/// Limits of one run. The service takes them from its configuration; the CLI uses the
/// defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunBudget {
    /// Most integrator steps (the launcher ODE; an axisymmetric run's field steps count
    /// once each as well).
    pub max_steps: u64,
    /// Longest wall-clock time of one run (s).
    pub max_wall_seconds: f64,
    /// Most control events (switch, release, stop, valve commands).
    pub max_events: usize,
    /// Most rows of the time series (the sampled rows and the events' own rows).
    pub max_series_samples: usize,
    /// Most cells over all the field frames an axisymmetric run keeps (frames × cells).
    pub max_frame_cells: u64,
    /// Largest serialised result (series + frames + result JSON), bytes.
    pub max_result_bytes: u64,
}

impl Default for RunBudget {
    fn default() -> Self {
        RunBudget {
            max_steps: 5_000_000,
            max_wall_seconds: 300.0,
            max_events: 10_000,
            max_series_samples: 200_000,
            max_frame_cells: 4_000_000,
            max_result_bytes: 128 << 20,
        }
    }
}

/// Bytes of one series row in JSON, at most (16 columns of a shortest round-trip f64:
/// up to 24 characters and a comma each).
pub const SERIES_ROW_BYTES: u64 = 16 * 25;
/// Bytes of one frame cell in JSON, at most (5 single-precision fields of up to 15
/// characters and a comma each).
pub const FRAME_CELL_BYTES: u64 = 5 * 16;

impl RunBudget {
    /// Upper estimate of the serialised size of `rows` series rows and `cells` frame cells.
    pub fn estimated_bytes(rows: f64, cells: f64) -> f64 {
        rows * SERIES_ROW_BYTES as f64 + cells * FRAME_CELL_BYTES as f64
    }
}
