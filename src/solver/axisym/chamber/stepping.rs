//! A coupling step: the piston's motion and the ports' deliveries over equal split
//! substeps, each an axial and a radial sweep in alternating order.

use super::{Chamber, Found, Refresh, Then};
use crate::solver::axisym::ports::PortFootprint;
use crate::solver::chambers::{Delivery, PistonMotion};
use crate::solver::SolverError;

impl Chamber {
    /// Move the piston to `piston_z1` over `dt` (s) and update every cell by the
    /// finite-volume balance (no ports). `piston_speed0` (m/s) is the piston's speed at
    /// the step's start: the piston-face wall problem uses it with the start state, so
    /// the work the gas does equals what the mechanics integrates from
    /// [`Chamber::piston_face_pressure`]. Call [`Chamber::finish`] afterwards.
    pub fn transport(
        &mut self,
        t: f64,
        dt: f64,
        piston_z1: f64,
        piston_speed0: f64,
    ) -> Result<(), SolverError> {
        self.source_rate = 0.0;
        self.split_step(&SplitStep {
            t,
            dt,
            piston_z1,
            piston_speed0,
            frozen: false,
            deliveries: &[],
            finish: None,
        })
    }

    /// Advance over one coupling step of `dt` (s) in `substeps` equal substeps: the
    /// piston moves linearly from its position to `piston.x1` (its speed interpolated
    /// linearly from `v0` to `v1` for the wall problem), and each port's delivery is
    /// shared equally among the substeps. The piston face's energy flux is the wall
    /// pressure of the step's start state for the whole step, so the work the gas
    /// does is exactly what the mechanics integrated from
    /// [`Chamber::piston_face_pressure`]; its momentum flux follows each substep's
    /// state (the wall problem at the piston's mean speed over each sweep). A substep
    /// that turns a cell non-physical is retaken as two halves
    /// (`Chamber::substep_retrying`). Returns the cell updates done.
    pub fn advance(
        &mut self,
        t: f64,
        dt: f64,
        piston: &PistonMotion,
        deliveries: &[(&PortFootprint, &Delivery)],
        substeps: usize,
    ) -> Result<u64, SolverError> {
        let k = substeps.max(1);
        let nr = self.nr;
        let mut frozen = std::mem::take(&mut self.frozen_piston);
        frozen.clear();
        frozen.extend((0..nr).map(|ir| self.piston_ring_pressure(ir, piston.v0)));
        self.frozen_piston = frozen;
        self.source_rate = 0.0;
        let (z0, h) = (self.piston_z, dt / k as f64);
        let shares: Vec<(&PortFootprint, Delivery)> = deliveries
            .iter()
            .map(|&(port, d)| {
                let share = Delivery {
                    mass: d.mass / k as f64,
                    energy: d.energy / k as f64,
                };
                (port, share)
            })
            .collect();
        let mut updates = 0u64;
        for j in 0..k {
            let s1 = (j + 1) as f64 / k as f64;
            let (z1, v1) = if j + 1 == k {
                (piston.x1, piston.v1)
            } else {
                (
                    z0 + (piston.x1 - z0) * s1,
                    piston.v0 + (piston.v1 - piston.v0) * s1,
                )
            };
            let v_start = piston.v0 + (piston.v1 - piston.v0) * (j as f64 / k as f64);
            let sub = Substep {
                t: t + j as f64 * h,
                dt: h,
                z1,
                v0: v_start,
                v1,
            };
            updates += self.substep_retrying(&sub, &shares, 0)?;
        }
        Ok(updates)
    }

    /// One substep of [`Chamber::advance`] with the ports' `shares` of it. When a cell
    /// turns non-physical, the chamber goes back to the substep's start and takes it
    /// as two halves (each half of the shares; the piston's path and the frozen work
    /// pressure unchanged, so the work and the deliveries are the same), at most
    /// [`MAX_RETRY_DEPTH`] times nested: a time-step cut for the positivity of a
    /// scheme that is positive only below some Courant number near a vacuum (the
    /// squeeze film, the receding piston). Returns the cell updates done.
    fn substep_retrying(
        &mut self,
        sub: &Substep,
        shares: &[(&PortFootprint, Delivery)],
        depth: usize,
    ) -> Result<u64, SolverError> {
        let mut backup = std::mem::take(&mut self.backup);
        backup.clone_from(&self.cons);
        let start = (self.piston_z, self.piston_speed, self.axial_first, self.nz);
        let updates = self.cells() as u64;
        // With an eddy viscosity the sweeps leave the refresh to `finish`, after the
        // viscous update (which reads the conserved states only).
        let viscous = self.scheme.eddy_viscosity > 0.0;
        let tried = self
            .split_step(&SplitStep {
                t: sub.t,
                dt: sub.dt,
                piston_z1: sub.z1,
                piston_speed0: sub.v0,
                frozen: true,
                deliveries: shares,
                finish: (!viscous).then_some(sub.v1),
            })
            .map(|()| self.diffuse(sub.dt))
            .and_then(|()| self.finish(sub.t + sub.dt, sub.v1));
        match tried {
            Err(failure @ SolverError::NonPhysical { .. }) if depth < MAX_RETRY_DEPTH => {
                std::mem::swap(&mut self.cons, &mut backup);
                self.backup = backup;
                let nz;
                (self.piston_z, self.piston_speed, self.axial_first, nz) = start;
                self.resize(nz);
                self.fresh = false;
                self.refresh::<true>(sub.t)?;
                let halves: Vec<(&PortFootprint, Delivery)> = shares
                    .iter()
                    .map(|&(port, d)| {
                        let half = Delivery {
                            mass: 0.5 * d.mass,
                            energy: 0.5 * d.energy,
                        };
                        (port, half)
                    })
                    .collect();
                let (z_mid, v_mid) = (0.5 * (start.0 + sub.z1), 0.5 * (sub.v0 + sub.v1));
                let first = Substep {
                    t: sub.t,
                    dt: 0.5 * sub.dt,
                    z1: z_mid,
                    v0: sub.v0,
                    v1: v_mid,
                };
                let second = Substep {
                    t: sub.t + 0.5 * sub.dt,
                    dt: 0.5 * sub.dt,
                    z1: sub.z1,
                    v0: v_mid,
                    v1: sub.v1,
                };
                // A failure of the halves is reported as this substep's own.
                let halves_done = self
                    .substep_retrying(&first, &halves, depth + 1)
                    .and_then(|a| Ok(a + self.substep_retrying(&second, &halves, depth + 1)?));
                match halves_done {
                    Ok(done) => Ok(updates + done),
                    Err(SolverError::NonPhysical { .. }) => Err(failure),
                    Err(other) => Err(other),
                }
            }
            other => {
                self.backup = backup;
                other.map(|()| updates)
            }
        }
    }

    /// One split step (see [`SplitStep`]): the axial and the radial sweep, in
    /// alternating order from step to step (Strang's second-order pairing over two
    /// steps), with the ports' deliveries deposited between them (mid-step) and the
    /// primitives recomputed before the second sweep. Each sweep deposits and refreshes
    /// its rows in the same pass as their update (fewer joins of the two threads, and
    /// the rows still in cache); with `finish` the second sweep also does
    /// [`Chamber::finish`]'s full refresh when no remap comes between.
    fn split_step(&mut self, step: &SplitStep) -> Result<(), SolverError> {
        let &SplitStep {
            t,
            dt,
            piston_z1,
            piston_speed0,
            frozen,
            deliveries,
            finish,
        } = step;
        let length1 = self.length_at(piston_z1);
        if length1.is_nan() || length1 <= 0.0 {
            return Err(SolverError::NonPhysical {
                t,
                location: format!("{} chamber", self.name),
                detail: format!("the piston reached the cover (length {length1:.3e} m)"),
            });
        }
        self.piston_speed = piston_speed0;
        self.fresh = false;
        // The deliveries from the states at the step's start (as the sweeps leave the
        // primitives alone until their refresh).
        // They go into the rows next to the cover as long as the cells when deposited:
        // after the axial sweep when it comes first.
        let deposit_dz = if self.axial_first {
            length1 / self.nz as f64
        } else {
            self.dz()
        };
        let mut deposits = std::mem::take(&mut self.deposits);
        deposits.clear();
        for (port, delivery) in deliveries {
            self.port_deposits(port, delivery, dt, deposit_dz, &mut deposits);
        }
        // A cell that fails here failed within the step ending at t + dt.
        let mid = Then {
            dt,
            deposits: &deposits,
            refresh: Some(Refresh {
                t: t + dt,
                full: false,
                piston_speed: piston_speed0,
            }),
        };
        let last = Then {
            dt,
            deposits: &[],
            refresh: finish
                .filter(|_| !self.remap_due(length1))
                .map(|v1| Refresh {
                    t: t + dt,
                    full: true,
                    piston_speed: v1,
                }),
        };
        let mut sweeps = || -> Result<(Found, Found), SolverError> {
            if self.axial_first {
                let first = self.axial_sweep(dt, piston_z1, frozen, &mid)?;
                Ok((first, self.radial_sweep(dt, &last)?))
            } else {
                let first = self.radial_sweep(dt, &mid)?;
                Ok((first, self.axial_sweep(dt, piston_z1, frozen, &last)?))
            }
        };
        let swept = sweeps();
        self.deposits = deposits;
        let (first, second) = swept?;
        self.source_rate = self.source_rate.max(first.source);
        if last.refresh.is_some() {
            self.max_rate = second.rate;
            self.peak_pressure = second.peak;
            self.fresh = true;
        }
        self.axial_first = !self.axial_first;
        Ok(())
    }

    /// Finish a step at time `t_end` (s): record the piston speed, remap if the cells
    /// left their size band, and recompute the primitives (failing on a non-physical
    /// cell) unless the step's last sweep did.
    pub fn finish(&mut self, t_end: f64, piston_speed: f64) -> Result<(), SolverError> {
        self.piston_speed = piston_speed;
        self.remap_if_needed();
        if std::mem::take(&mut self.fresh) {
            return Ok(());
        }
        self.refresh::<true>(t_end)
    }
}

/// Most nested halvings of a substep that turned a cell non-physical
/// ([`Chamber::substep_retrying`]): down to 1/8 of the Courant step.
pub const MAX_RETRY_DEPTH: usize = 3;

/// One substep of [`Chamber::advance`]: from `t` over `dt` (s), the piston moving to
/// `z1` (m), its speed from `v0` to `v1` (m/s).
struct Substep {
    t: f64,
    dt: f64,
    z1: f64,
    v0: f64,
    v1: f64,
}

/// One split step of [`Chamber::split_step`]: from `t` over `dt` (s), the piston moving
/// to `piston_z1` (m) from the speed `piston_speed0` (m/s) at the step's start.
struct SplitStep<'a> {
    t: f64,
    dt: f64,
    piston_z1: f64,
    piston_speed0: f64,
    /// Take the piston's energy flux from `frozen_piston` (see [`Chamber::advance`]).
    frozen: bool,
    /// The ports' deliveries over the step.
    deliveries: &'a [(&'a PortFootprint, Delivery)],
    /// The piston speed at the step's end (m/s), when the step ends a substep of
    /// [`Chamber::advance`].
    finish: Option<f64>,
}
