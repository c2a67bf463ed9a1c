//! Field frames at `t_end / frames` intervals (field models only).

use super::Chambers;
use crate::case::{Case, DriveSide};
use crate::solver::budget::Meter;
use crate::solver::output::FieldFrames;
use crate::solver::SolverError;

/// The frames a run has taken, and when the next one is due.
pub(super) struct FrameLog {
    frames: Option<FieldFrames>,
    interval: f64,
    next: f64,
}

impl FrameLog {
    pub(super) fn new(case: &Case, chambers: &Chambers) -> FrameLog {
        let frames = match chambers {
            Chambers::Lumped => None,
            Chambers::Field(_) => Some(FieldFrames {
                bore_radius: case.cylinder.bore / 2.0,
                rod_radius: case.cylinder.rod_diameter / 2.0,
                stroke: case.cylinder.stroke,
                drive_side: match case.cylinder.drive_side {
                    DriveSide::Rod => "rod",
                    DriveSide::Cap => "cap",
                }
                .to_string(),
                frames: Vec::new(),
            }),
        };
        let count = case.solver.frames.max(1);
        FrameLog {
            frames,
            interval: case.solver.t_end / count as f64,
            next: 0.0,
        }
    }

    pub(super) fn capture(
        &mut self,
        chambers: &Chambers,
        t: f64,
        x: f64,
        meter: &mut Meter,
    ) -> Result<(), SolverError> {
        if let (Some(log), Chambers::Field(field)) = (&mut self.frames, chambers) {
            if t >= self.next - 1e-15 {
                let frame = field.frame(t, x);
                meter.frame((frame.drive.p.len() + frame.cushion.p.len()) as u64, t)?;
                log.frames.push(frame);
                self.next = (log.frames.len() as f64) * self.interval;
            }
        }
        Ok(())
    }

    pub(super) fn finish(self) -> Option<FieldFrames> {
        self.frames
    }
}
