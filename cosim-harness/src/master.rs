//! The co-simulation master: fixed-step Gauss–Seidel or Jacobi over FMI
//! 2.0 Co-Simulation slaves, with estimator blocks as sinks.
//!
//! ```text
//! instantiate, set parameters and start values, setup experiment (t0, stop),
//! enter and exit initialisation; read outputs; record t0
//! for k = 0 .. n−1, t_k = t0 + k h (t_n = stop):
//!   Gauss–Seidel: for each FMU in file order:
//!                   set its inputs from the latest outputs; doStep(t_k, t_{k+1} − t_k); read its outputs
//!   Jacobi:       set every input from the outputs at t_k; doStep every FMU; read every output
//!   each estimator: z = its measured outputs at t_{k+1} + seeded noise; step(t_{k+1}, z)
//!   record t_{k+1}; update the analysis
//! terminate every FMU
//! ```
//!
//! Inputs are set at the start of each step only (not during
//! initialisation), as FMPy's container_fmu does. A step that returns
//! fmi2Discard, fmi2Error, fmi2Fatal or fmi2Pending ends the run: the
//! outcome names the instance, the time and the FMU's messages, and
//! everything recorded until then is written.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{SyncSender, sync_channel};
use std::time::Instant;

use fmu_export::fmi2::model_description::BaseType;
use rotor_model::WhirlWindow;
use serde::Serialize;

use crate::HarnessError;
use crate::analysis::{ForceErrorSummary, ForceErrors};
use crate::estimator::{Estimate, Noise, StepOutcome};
use crate::fmu::{CallFailure, Slave};
use crate::output::OutputDir;
use crate::plan::{Column, Link, Plan, Reads, Slot};
use crate::plots::{self, Traces};
use crate::scenario::{Algorithm, Grid};

/// How a run ended. Not an error: every outcome writes its results.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "outcome", rename_all = "kebab-case")]
pub enum Outcome {
    /// All steps done.
    Completed,
    /// An FMU call failed mid-run.
    Failed {
        /// Instance name.
        instance: String,
        /// The C function.
        function: String,
        /// Communication point at which the failing step started, s.
        time_s: f64,
        /// fmi2Discard, fmi2Error, fmi2Fatal or fmi2Pending.
        status: String,
        /// What the FMU logged.
        message: String,
    },
    /// Stopped by the stop flag (Ctrl-C).
    Interrupted {
        /// Time of the last recorded step, s.
        time_s: f64,
    },
}

/// Per-estimator figures of `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EstimatorSummary {
    /// "paper", "stabilised", "constrained" or "mhe".
    pub kind: String,
    /// The filter's linear-algebra back end: "structured-faer" in physical
    /// coordinates, "modal" with `coordinates = "modal"`
    /// (`ekf::Backend::name`); kind `mhe` names its arrival filter's.
    pub backend: String,
    /// Whether it diverged.
    pub diverged: bool,
    /// Time of the first diverged step, s.
    pub diverged_at_s: Option<f64>,
    /// Why, if it diverged.
    pub divergence: Option<String>,
    /// Steps whose measurement was skipped (not finite).
    pub skipped_updates: u64,
    /// Steps whose optimiser failed, so that the estimate is the fallback
    /// filter's (kind `mhe`: clarabel status other than solved); null for
    /// estimators without an optimiser.
    pub solver_fallbacks: Option<u64>,
    /// Steps whose measurement the NIS outlier gate rejected.
    pub gated_updates: u64,
    /// Eqs. (44)–(45).
    #[serde(flatten)]
    pub errors: ForceErrorSummary,
}

/// The whole `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// How the run ended, with details.
    #[serde(flatten)]
    pub outcome: Outcome,
    /// "none", "forward" or "backward" from φ* over the last second
    /// (`rotor_model::WhirlWindow`); null without a RotorContact instance or
    /// when the run ended before that second.
    pub whirl: Option<String>,
    /// "none", "partial" or "full-annular" over the last second.
    pub rub: Option<String>,
    /// Mean dφ*/dt over the last second, rad/s.
    pub whirl_rate_rad_s: Option<f64>,
    /// Share of the last second in contact.
    pub contact_fraction_last_s: Option<f64>,
    /// First communication point with Θ = 1, s.
    pub first_contact_s: Option<f64>,
    /// Largest d5 over the run, m.
    pub max_d5_m: Option<f64>,
    /// Largest |F_c| over the run, N.
    pub max_contact_force_n: Option<f64>,
    /// The clearance r0 of the analysed rotor, m.
    pub clearance_m: Option<f64>,
    /// Wall-clock time of the run (initialisation to the last step), s.
    pub wall_time_s: f64,
    /// Whether any estimator diverged.
    pub diverged: bool,
    /// Eqs. (44)–(45) and status per estimator.
    pub estimators: std::collections::BTreeMap<String, EstimatorSummary>,
    /// Communication steps done / planned.
    pub steps_done: u64,
    /// Planned steps.
    pub steps_planned: u64,
    /// Last recorded time, s.
    pub end_time_s: f64,
    /// Communication step, s.
    pub step_s: f64,
    /// "gauss-seidel" or "jacobi".
    pub algorithm: String,
    /// Per instance: the FMU file (or how it was provided), model name and
    /// GUID.
    pub fmus: std::collections::BTreeMap<String, FmuInfo>,
    /// The connections, "from -> to".
    pub connections: Vec<String>,
    /// The RotorContact instance whose whirl, contact and forces are
    /// analysed (null: none).
    pub analysed_rotor: Option<String>,
    /// The files written.
    pub files: Vec<String>,
    /// Memory of the process after the first step and after the last one
    /// (null where `/proc/self/status` cannot be read).
    pub memory: Option<MemoryFigures>,
}

/// Resident set of the process, from `/proc/self/status` (Linux), kB.
/// `start` is read after the first communication step (FMUs instantiated,
/// estimators built, output files open), `end` after the last step and
/// before the plots are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct MemoryFigures {
    /// Peak resident set (VmHWM) after the first step, kB.
    pub peak_rss_start_kb: u64,
    /// Resident set (VmRSS) after the first step, kB.
    pub rss_start_kb: u64,
    /// Peak resident set (VmHWM) after the last step, kB.
    pub peak_rss_end_kb: u64,
    /// Resident set (VmRSS) after the last step, kB.
    pub rss_end_kb: u64,
}

/// `(VmHWM, VmRSS)` of this process in kB, if `/proc/self/status` has them.
pub fn memory_now() -> Option<(u64, u64)> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|rest| rest.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
    };
    Some((field("VmHWM:")?, field("VmRSS:")?))
}

/// One FMU of the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FmuInfo {
    /// Where it came from.
    pub file: String,
    /// modelName.
    pub model: String,
    /// guid.
    pub guid: String,
    /// generationTool.
    pub generation_tool: String,
}

/// Options of a run.
#[derive(Default)]
pub struct RunOptions<'a> {
    /// Set to true to stop the run after the current step (Ctrl-C).
    pub stop: Option<Arc<AtomicBool>>,
    /// Called after every step with (steps done, steps planned).
    pub progress: Option<&'a mut dyn FnMut(u64, u64)>,
    /// Draw no plots even if the scenario asks for them.
    pub no_plots: bool,
    /// Step the FMUs on the calling thread, between the estimators' steps
    /// (default: false, pipelined: with at least one estimator block, a
    /// second thread steps the FMUs up to about `PIPELINE_CHUNK_STEPS` ×
    /// `PIPELINE_CHUNKS` (the `master` module's constants) communication
    /// steps ahead of the estimators and the recording; see
    /// [`Session::run`]). The results are the same bits either way.
    pub serial: bool,
}

/// Communication steps the FMU thread of a pipelined run hands over at a
/// time: one hand-over (a wake-up of the recording thread) per 16 steps
/// rather than per step.
pub const PIPELINE_CHUNK_STEPS: usize = 16;
/// Chunks of steps the FMU thread may be ahead of the recording thread.
pub const PIPELINE_CHUNKS: usize = 8;

/// A plan whose FMUs are instantiated and initialised at t0.
pub struct Session {
    plan: Plan,
    fmus: Fmus,
    started: Instant,
    clearance: Option<f64>,
}

/// What the master read from every instance after one step.
#[derive(Debug, Clone)]
struct Readings {
    /// Per instance: Real, Integer and Boolean read buffers.
    real: Vec<Vec<f64>>,
    integer: Vec<Vec<i32>>,
    boolean: Vec<Vec<bool>>,
}

impl Readings {
    fn value(&self, slot: Slot) -> f64 {
        match slot.ty {
            BaseType::Real => self.real[slot.inst][slot.index],
            BaseType::Integer => f64::from(self.integer[slot.inst][slot.index]),
            BaseType::Boolean => f64::from(u8::from(self.boolean[slot.inst][slot.index])),
            BaseType::String => f64::NAN,
        }
    }

    fn real(&self, slot: Slot) -> f64 {
        self.real[slot.inst][slot.index]
    }

    /// Appends every value to `chunk` (one step of a pipelined run).
    fn push_to(&self, chunk: &mut Chunk) {
        for r in &self.real {
            chunk.real.extend_from_slice(r);
        }
        for r in &self.integer {
            chunk.integer.extend_from_slice(r);
        }
        for r in &self.boolean {
            chunk.boolean.extend_from_slice(r);
        }
        chunk.steps += 1;
    }

    /// Takes the values of step `k` of `chunk`, as [`Readings::push_to`]
    /// laid them out.
    fn load_from(&mut self, chunk: &Chunk, k: usize) {
        fn load<T: Copy>(to: &mut [Vec<T>], from: &[T], k: usize) {
            let per_step: usize = to.iter().map(Vec::len).sum();
            let mut at = k * per_step;
            for r in to {
                let n = r.len();
                r.copy_from_slice(&from[at..at + n]);
                at += n;
            }
        }
        load(&mut self.real, &chunk.real, k);
        load(&mut self.integer, &chunk.integer, k);
        load(&mut self.boolean, &chunk.boolean, k);
    }
}

/// Steps of a pipelined run on their way from the FMU thread to the
/// recording thread, and the failure that ended them, if one did.
#[derive(Debug, Default)]
struct Chunk {
    real: Vec<f64>,
    integer: Vec<i32>,
    boolean: Vec<bool>,
    steps: usize,
    failure: Option<CallFailure>,
}

/// The FMU side of a session: the instances, what the master reads from
/// them, and how they are coupled.
struct Fmus {
    slaves: Vec<Slave>,
    now: Readings,
    reads: Vec<Reads>,
    links: Vec<Link>,
    algorithm: Algorithm,
}

impl Plan {
    /// Instantiates every FMU, sets the scenario's values and initialises.
    /// Fails (without touching any output) on a NULL instance (GUID
    /// mismatch), a refused value or a failed initialisation.
    pub fn start(self) -> Result<Session, HarnessError> {
        let started = Instant::now();
        let mut slaves = Vec::with_capacity(self.instances.len());
        for inst in &self.instances {
            let mut s = inst.fmu.instantiate(&inst.name, inst.logging)?;
            for (vr, v) in &inst.settings {
                s.set(*vr, v).map_err(CallFailure::into_error)?;
            }
            s.enter_initialization(self.grid.start, Some(self.grid.stop))
                .map_err(CallFailure::into_error)?;
            slaves.push(s);
        }
        for s in &mut slaves {
            s.exit_initialization().map_err(CallFailure::into_error)?;
        }
        let n = self.instances.len();
        let fmus = Fmus {
            now: Readings {
                real: (0..n).map(|i| vec![0.0; self.instances[i].reads.real.len()]).collect(),
                integer: (0..n).map(|i| vec![0; self.instances[i].reads.integer.len()]).collect(),
                boolean: (0..n)
                    .map(|i| vec![false; self.instances[i].reads.boolean.len()])
                    .collect(),
            },
            reads: self.instances.iter().map(|i| i.reads.clone()).collect(),
            links: self.links.clone(),
            algorithm: self.algorithm,
            slaves,
        };
        let mut session = Session {
            plan: self,
            fmus,
            started,
            clearance: None,
        };
        for i in 0..n {
            session.fmus.read(i).map_err(CallFailure::into_error)?;
        }
        if let Some(a) = &session.plan.analysis {
            let mut r0 = [0.0];
            session.fmus.slaves[a.inst]
                .get_real(&[a.r0_vr], &mut r0)
                .map_err(CallFailure::into_error)?;
            session.clearance = Some(r0[0]);
        }
        Ok(session)
    }
}

struct EstimatorState {
    noise: Noise,
    z: Vec<f64>,
    errors: ForceErrors,
    diverged_at: Option<f64>,
    divergence: Option<String>,
    skipped: u64,
    gated: u64,
    estimate: Estimate,
}

impl Fmus {
    fn read(&mut self, i: usize) -> Result<(), CallFailure> {
        let reads = &self.reads[i];
        let s = &mut self.slaves[i];
        if !reads.real.is_empty() {
            s.get_real(&reads.real, &mut self.now.real[i])?;
        }
        if !reads.integer.is_empty() {
            s.get_integer(&reads.integer, &mut self.now.integer[i])?;
        }
        if !reads.boolean.is_empty() {
            s.get_boolean(&reads.boolean, &mut self.now.boolean[i])?;
        }
        Ok(())
    }

    /// Sets the inputs of instance `to` from the current buffers.
    fn set_inputs(&mut self, to: usize) -> Result<(), CallFailure> {
        for l in self.links.iter().filter(|l| l.to_inst == to) {
            let s = &mut self.slaves[to];
            let f = l.from;
            let now = &self.now;
            match f.ty {
                BaseType::Real => s.set_real(&[l.to_vr], &[now.real[f.inst][f.index]])?,
                BaseType::Integer => s.set_integer(&[l.to_vr], &[now.integer[f.inst][f.index]])?,
                BaseType::Boolean => s.set_boolean(&[l.to_vr], &[now.boolean[f.inst][f.index]])?,
                BaseType::String => unreachable!("rejected by the plan"),
            }
        }
        Ok(())
    }

    /// One communication step from `t` to `t + h`.
    fn step(&mut self, t: f64, h: f64) -> Result<(), CallFailure> {
        let n = self.slaves.len();
        match self.algorithm {
            Algorithm::GaussSeidel => {
                for i in 0..n {
                    self.set_inputs(i)?;
                    self.slaves[i].do_step(t, h)?;
                    self.read(i)?;
                }
            }
            Algorithm::Jacobi => {
                for i in 0..n {
                    self.set_inputs(i)?;
                }
                for i in 0..n {
                    self.slaves[i].do_step(t, h)?;
                }
                for i in 0..n {
                    self.read(i)?;
                }
            }
        }
        Ok(())
    }

    /// The FMU thread of a pipelined run: every step of `grid`, with the
    /// same times as the serial loop of [`Session::run`], sent to `tx` in
    /// chunks of [`PIPELINE_CHUNK_STEPS`]; a failed step ends the run, its
    /// failure sent after the steps before it. Returns early when the
    /// recording thread has stopped listening (interrupted, or an I/O
    /// error).
    fn produce(&mut self, grid: Grid, tx: SyncSender<Chunk>) {
        let mut chunk = Chunk::default();
        let mut t = grid.start;
        for k in 1..=grid.steps {
            let t_next = grid.time(k);
            if let Err(f) = self.step(t, t_next - t) {
                chunk.failure = Some(f);
                let _ = tx.send(chunk);
                return;
            }
            self.now.push_to(&mut chunk);
            t = t_next;
            if (chunk.steps == PIPELINE_CHUNK_STEPS || k == grid.steps) && tx.send(std::mem::take(&mut chunk)).is_err()
            {
                return;
            }
        }
    }
}

/// Where the recording loop of [`Session::run`] gets each step's readings
/// from: `fmu_step(t, h, readings)` steps every FMU from `t` by `h` (or
/// takes that step from the FMU thread) and leaves what was read in
/// `readings`.
type StepSource<'a> = Box<dyn FnMut(f64, f64, &mut Readings) -> Result<(), CallFailure> + 'a>;

impl Session {
    /// The CSV header of the run.
    pub fn header(&self) -> Vec<String> {
        let mut h = vec!["time".to_owned()];
        h.extend(self.plan.column_names());
        h
    }

    /// Runs to the stop time (or to a failure or the stop flag), writing
    /// `results.csv`, `summary.json`, `scenario.toml` and the plots into
    /// `out`. Returns the summary; `Err` only for I/O and plotting
    /// failures.
    pub fn run(mut self, out: &std::path::Path, mut options: RunOptions) -> Result<Summary, HarnessError> {
        let mut dir = OutputDir::create(out)?;
        let mut csv = dir.csv("results.csv", &self.header())?;
        let grid = self.plan.grid;
        let mut states: Vec<EstimatorState> = self
            .plan
            .estimators
            .iter()
            .map(|e| EstimatorState {
                noise: Noise::new(e.noise_std, e.seed),
                z: vec![0.0; e.measurements.len()],
                errors: ForceErrors::default(),
                diverged_at: None,
                divergence: None,
                skipped: 0,
                gated: 0,
                estimate: e.estimator.estimate(),
            })
            .collect();
        // φ* over the last second; the window is opened at its first sample,
        // with the sense of Ω then (the unbalance's, eq. 3).
        let window_start = grid.stop - 1.0;
        let mut whirl: Option<WhirlWindow> = None;
        let stride = (grid.steps / plots::MAX_POINTS).max(1);
        let mut traces = Traces::new(&self.plan.estimators.iter().map(|e| e.name.clone()).collect::<Vec<_>>());
        let mut first_contact = None;
        let mut max_d5: Option<f64> = None;
        let mut max_force: Option<f64> = None;
        let mut row = vec![0.0; 1 + self.plan.columns.len()];
        let mut outcome = Outcome::Completed;
        let mut done = 0u64;
        let mut t = grid.start;
        let mut memory_start = None;
        // The readings of the step that led to t: those of the
        // initialisation first.
        let mut readings = self.fmus.now.clone();
        // Pipelined: the estimators only read the FMUs (nothing of theirs is
        // fed back), so the FMU thread can step ahead while this one runs
        // the estimators and records. Every step sees the same readings in
        // the same order as in the serial loop, so the results are the same
        // bits; only the wall time differs (the CPU time is the same, on two
        // cores). An interrupted run leaves the FMUs up to
        // PIPELINE_CHUNK_STEPS × (PIPELINE_CHUNKS + 2) steps past the last
        // recorded one; nothing is read from them after that.
        let pipelined = !options.serial && !self.plan.estimators.is_empty();
        let fmus = &mut self.fmus;
        std::thread::scope(|scope| -> Result<(), HarnessError> {
            let mut fmu_step: StepSource = if pipelined {
                let (tx, rx) = sync_channel::<Chunk>(PIPELINE_CHUNKS);
                scope.spawn(move || fmus.produce(grid, tx));
                let mut chunk = Chunk::default();
                let mut next = 0;
                Box::new(move |_, _, readings| {
                    loop {
                        if next < chunk.steps {
                            readings.load_from(&chunk, next);
                            next += 1;
                            return Ok(());
                        }
                        if let Some(f) = chunk.failure.take() {
                            return Err(f);
                        }
                        // The FMU thread sends every step, and the failure that
                        // ends them, before it ends: a closed channel here is a
                        // panic there, which the scope passes on.
                        chunk = rx.recv().expect("the FMU thread ended before the run");
                        next = 0;
                    }
                })
            } else {
                Box::new(move |t, h, readings| {
                    fmus.step(t, h)?;
                    readings.clone_from(&fmus.now);
                    Ok(())
                })
            };
            loop {
                if done == 1 {
                    memory_start = memory_now();
                }
                // Record t (after the step that led here).
                row[0] = t;
                for (c, (_, col)) in self.plan.columns.iter().enumerate() {
                    row[c + 1] = match *col {
                        Column::Var(slot) => readings.value(slot),
                        Column::Estimate { est, which } => states[est].estimate.values()[which],
                        Column::Measurement { est, channel } => states[est].z[channel],
                    };
                }
                csv.row(&row)?;
                if let Some(a) = &self.plan.analysis {
                    let [phi_whirl, omega, y5, x5, d5, fc_y, fc_x] = a.reals.map(|s| readings.value(s));
                    let contact = readings.value(a.contact) != 0.0;
                    if t >= window_start - 1e-9 * grid.step {
                        whirl
                            .get_or_insert_with(|| WhirlWindow::new(t, omega))
                            .push(t, phi_whirl, contact);
                    }
                    if contact && first_contact.is_none() {
                        first_contact = Some(t);
                    }
                    max_d5 = Some(max_d5.map_or(d5, |m: f64| m.max(d5)));
                    let f = fc_y.hypot(fc_x);
                    max_force = Some(max_force.map_or(f, |m: f64| m.max(f)));
                    if done.is_multiple_of(stride) {
                        traces.push(t, y5, x5, d5, fc_y, fc_x, states.iter().map(|s| s.estimate));
                    }
                }
                if let Some(p) = options.progress.as_mut() {
                    p(done, grid.steps);
                }
                if done == grid.steps {
                    break;
                }
                if options.stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed)) {
                    outcome = Outcome::Interrupted { time_s: t };
                    break;
                }
                let t_next = grid.time(done + 1);
                if let Err(f) = fmu_step(t, t_next - t, &mut readings) {
                    outcome = Outcome::Failed {
                        instance: f.instance,
                        function: f.function.to_owned(),
                        time_s: t,
                        status: f.status.name().to_owned(),
                        message: f.messages,
                    };
                    break;
                }
                done += 1;
                t = t_next;
                for (e, st) in self.plan.estimators.iter_mut().zip(&mut states) {
                    for (z, slot) in st.z.iter_mut().zip(&e.measurements) {
                        *z = match slot.ty {
                            BaseType::Real => readings.real(*slot),
                            _ => unreachable!("measurements are Real"),
                        };
                    }
                    st.noise.apply(&mut st.z);
                    match e.estimator.step(t, &st.z)? {
                        StepOutcome::Updated => {}
                        StepOutcome::Skipped => st.skipped += 1,
                        StepOutcome::Gated => st.gated += 1,
                        StepOutcome::Diverged(why) => {
                            if st.diverged_at.is_none() {
                                st.diverged_at = Some(t);
                                st.divergence = Some(why);
                            }
                        }
                    }
                    st.estimate = e.estimator.estimate();
                    let [ty, tx] = e.truth;
                    st.errors
                        .push(readings.real(ty), readings.real(tx), st.estimate.fc_y, st.estimate.fc_x);
                }
            }
            Ok(())
        })?;
        let wall_time_s = self.started.elapsed().as_secs_f64();
        let memory = match (memory_start.or_else(memory_now), memory_now()) {
            (Some((hwm0, rss0)), Some((hwm1, rss1))) => Some(MemoryFigures {
                peak_rss_start_kb: hwm0,
                rss_start_kb: rss0,
                peak_rss_end_kb: hwm1,
                rss_end_kb: rss1,
            }),
            _ => None,
        };
        // Terminate the instances that can be (not after Error/Fatal).
        let failed = match &outcome {
            Outcome::Failed { instance, .. } => Some(instance.clone()),
            _ => None,
        };
        for s in &mut self.fmus.slaves {
            if failed.as_deref() != Some(s.name()) {
                let _ = s.terminate();
            }
        }
        csv.finish(&mut dir)?;

        let mut estimators = std::collections::BTreeMap::new();
        for (e, st) in self.plan.estimators.iter().zip(&states) {
            estimators.insert(
                e.name.clone(),
                EstimatorSummary {
                    kind: e.kind.as_str().to_owned(),
                    backend: e.estimator.backend_name(),
                    diverged: st.diverged_at.is_some(),
                    diverged_at_s: st.diverged_at,
                    divergence: st.divergence.clone(),
                    skipped_updates: st.skipped,
                    solver_fallbacks: e.estimator.solver_fallbacks(),
                    gated_updates: st.gated,
                    errors: st.errors.summary(),
                },
            );
        }
        // The last second must have been run for a whirl verdict.
        let whirl_summary = if done == grid.steps {
            whirl.as_ref().and_then(WhirlWindow::summary)
        } else {
            None
        };
        let mut fmus = std::collections::BTreeMap::new();
        for inst in &self.plan.instances {
            let md = &inst.fmu.description().model;
            fmus.insert(
                inst.name.clone(),
                FmuInfo {
                    file: inst.origin.clone(),
                    model: md.model_name.clone(),
                    guid: md.guid.clone(),
                    generation_tool: md.generation_tool.clone(),
                },
            );
        }
        let mut summary = Summary {
            scenario: self.plan.scenario.name.clone(),
            outcome,
            whirl: whirl_summary.map(|w| w.whirl.as_str().to_owned()),
            rub: whirl_summary.map(|w| {
                match w.rub {
                    rotor_model::Rub::None => "none",
                    rotor_model::Rub::Partial => "partial",
                    rotor_model::Rub::FullAnnular => "full-annular",
                }
                .to_owned()
            }),
            whirl_rate_rad_s: whirl_summary.map(|w| w.rate),
            contact_fraction_last_s: whirl_summary.map(|w| w.contact_fraction),
            first_contact_s: first_contact,
            max_d5_m: max_d5,
            max_contact_force_n: max_force,
            clearance_m: self.clearance,
            wall_time_s,
            diverged: states.iter().any(|s| s.diverged_at.is_some()),
            estimators,
            steps_done: done,
            steps_planned: grid.steps,
            end_time_s: t,
            step_s: grid.step,
            algorithm: self.plan.algorithm.as_str().to_owned(),
            fmus,
            connections: self
                .plan
                .links
                .iter()
                .map(|l| format!("{} -> {}", l.from_name, l.to_name))
                .collect(),
            analysed_rotor: self.plan.analysis.as_ref().map(|a| a.rotor.clone()),
            files: Vec::new(),
            memory,
        };
        dir.write("scenario.toml", self.plan.scenario.file.to_toml_string().as_bytes())?;
        let draw = self.plan.analysis.as_ref().is_some_and(|a| a.plots) && !options.no_plots;
        if draw {
            plots::draw(&mut dir, &traces, self.clearance.unwrap_or(f64::NAN))?;
        }
        let mut files: Vec<String> = dir.produced().to_vec();
        files.push("summary.json".into());
        summary.files = files;
        let json = serde_json::to_string_pretty(&summary).expect("the summary serialises");
        dir.write("summary.json", format!("{json}\n").as_bytes())?;
        dir.remove_stale()?;
        Ok(summary)
    }
}

impl Summary {
    /// The short report printed by `rotorsim run`.
    pub fn short_report(&self, out: &std::path::Path) -> String {
        let mut s = String::new();
        let f = |x: Option<f64>, unit: &str| x.map_or("n/a".to_owned(), |v| format!("{v:.3}{unit}"));
        s.push_str(&format!("scenario {}: ", self.scenario));
        match &self.outcome {
            Outcome::Completed => s.push_str(&format!(
                "completed {} steps to t = {} s",
                self.steps_done, self.end_time_s
            )),
            Outcome::Interrupted { time_s } => s.push_str(&format!(
                "INTERRUPTED at t = {time_s} s after {} steps",
                self.steps_done
            )),
            Outcome::Failed {
                instance,
                function,
                time_s,
                status,
                message,
            } => s.push_str(&format!(
                "FAILED: instance `{instance}`: {function} at t = {time_s} s returned {status} ({message}); \
                 {} steps recorded",
                self.steps_done
            )),
        }
        s.push_str(&format!(" in {:.1} s wall time\n", self.wall_time_s));
        if self.clearance_m.is_some() {
            s.push_str(&format!(
                "  whirl (last second): {}{}\n  first contact: {}\n",
                self.whirl.as_deref().unwrap_or("n/a"),
                match (&self.rub, self.whirl_rate_rad_s) {
                    (Some(r), Some(w)) => format!(" (rub {r}, dphi*/dt = {w:.1} rad/s)"),
                    _ => String::new(),
                },
                f(self.first_contact_s, " s"),
            ));
        }
        for (name, e) in &self.estimators {
            s.push_str(&format!(
                "  estimator {name} ({}): median p_x = {} %, median p_y = {} % (eqs. 44-45); |F| > 5000 N: {} %, {} %; \
                 {} gated, {} skipped updates{}{}\n",
                e.kind,
                f(e.errors.median_px, ""),
                f(e.errors.median_py, ""),
                f(e.errors.median_px_5000, ""),
                f(e.errors.median_py_5000, ""),
                e.gated_updates,
                e.skipped_updates,
                match e.solver_fallbacks {
                    Some(n) => format!(", {n} solver fallbacks"),
                    None => String::new(),
                },
                match e.diverged_at_s {
                    Some(t) => format!("; DIVERGED at t = {t} s"),
                    None => String::new(),
                }
            ));
        }
        if let Some(m) = &self.memory {
            s.push_str(&format!(
                "  memory: peak RSS {:.1} MB after the first step, {:.1} MB at the end (RSS {:.1} -> {:.1} MB)\n",
                m.peak_rss_start_kb as f64 / 1024.0,
                m.peak_rss_end_kb as f64 / 1024.0,
                m.rss_start_kb as f64 / 1024.0,
                m.rss_end_kb as f64 / 1024.0
            ));
        }
        s.push_str(&format!("  results: {}\n", out.display()));
        s
    }

    /// Where results.csv is.
    pub fn results_csv(out: &std::path::Path) -> PathBuf {
        out.join("results.csv")
    }
}
