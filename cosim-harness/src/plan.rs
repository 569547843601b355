//! From a scenario to a runnable plan: load every FMU, resolve every name,
//! check every type, build the estimators. Nothing here touches the output
//! folder, so a scenario error never overwrites an earlier result.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use fmu_export::fmi2::model_description::{BaseType, Causality, ScalarVariable};

use crate::builtin::{self, ProvidedFmu};
use crate::estimator::{EkfEstimator, Estimator};
use crate::fmu::{self, Fmu, Value};
use crate::scenario::{Algorithm, EstimatorKind, Grid, Scenario, split_name};
use crate::{HarnessError, estimator::Estimate};

/// Options that do not belong in a scenario file.
#[derive(Debug, Clone, Default)]
pub struct PlanOptions {
    /// The rotor FMU to use for `builtin:RotorContact` (default: see
    /// [`crate::builtin::rotor_fmu`]).
    pub rotor_fmu: Option<PathBuf>,
}

/// Where a value is kept after it is read from an FMU: instance, type and
/// index into that instance's buffer of the type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) struct Slot {
    pub inst: usize,
    pub ty: BaseType,
    pub index: usize,
}

/// The values the master reads from one instance after each step.
#[derive(Debug, Clone, Default)]
pub(crate) struct Reads {
    pub real: Vec<u32>,
    pub integer: Vec<u32>,
    pub boolean: Vec<u32>,
}

impl Reads {
    fn slot(&mut self, inst: usize, ty: BaseType, vr: u32) -> Slot {
        let list = match ty {
            BaseType::Real => &mut self.real,
            BaseType::Integer => &mut self.integer,
            BaseType::Boolean => &mut self.boolean,
            BaseType::String => unreachable!("strings are rejected before"),
        };
        let index = list.iter().position(|&v| v == vr).unwrap_or_else(|| {
            list.push(vr);
            list.len() - 1
        });
        Slot { inst, ty, index }
    }
}

/// One FMU instance of the plan.
pub(crate) struct InstancePlan {
    pub name: String,
    pub fmu: Arc<Fmu>,
    pub origin: String,
    pub logging: bool,
    /// (value reference, value) set before initialisation.
    pub settings: Vec<(u32, Value)>,
    pub reads: Reads,
}

/// A connection: a read slot of the source, a value reference of the
/// destination.
#[derive(Debug, Clone)]
pub(crate) struct Link {
    pub from: Slot,
    pub to_inst: usize,
    pub to_vr: u32,
    pub from_name: String,
    pub to_name: String,
}

/// One estimator block.
pub(crate) struct EstimatorPlan {
    pub name: String,
    pub kind: EstimatorKind,
    pub estimator: Box<dyn Estimator>,
    pub measurements: Vec<Slot>,
    pub measurement_names: Vec<String>,
    pub noise_std: f64,
    pub seed: u64,
    /// Truth slots (F_cy, F_cx) of the observed rotor.
    pub truth: [Slot; 2],
}

/// A CSV column after `time`.
#[derive(Debug, Clone)]
pub(crate) enum Column {
    Var(Slot),
    Estimate { est: usize, which: usize },
    Measurement { est: usize, channel: usize },
}

/// What the analysis reads from the rotor instance.
#[derive(Debug, Clone)]
pub(crate) struct AnalysisPlan {
    pub rotor: String,
    /// phi_whirl, Omega, y5, x5, d5, Fc_y, Fc_x.
    pub reals: [Slot; 7],
    /// contact.
    pub contact: Slot,
    /// Value reference of the clearance parameter r0.
    pub r0_vr: u32,
    pub inst: usize,
    pub plots: bool,
}

/// A scenario whose FMUs are loaded and whose names all resolve.
pub struct Plan {
    pub(crate) scenario: Scenario,
    pub(crate) grid: Grid,
    pub(crate) algorithm: Algorithm,
    pub(crate) instances: Vec<InstancePlan>,
    pub(crate) links: Vec<Link>,
    pub(crate) estimators: Vec<EstimatorPlan>,
    pub(crate) columns: Vec<(String, Column)>,
    pub(crate) analysis: Option<AnalysisPlan>,
    /// Packed or built FMU files, alive as long as the plan.
    _provided: Vec<ProvidedFmu>,
}

impl std::fmt::Debug for Plan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Plan")
            .field("scenario", &self.scenario.name)
            .field("grid", &self.grid)
            .field("instances", &self.instances.iter().map(|i| &i.name).collect::<Vec<_>>())
            .field("columns", &self.columns.iter().map(|c| &c.0).collect::<Vec<_>>())
            .finish()
    }
}

/// The variables of RotorContact the analysis and the estimators use.
const ROTOR_REALS: [&str; 7] = ["phi_whirl", "Omega", "y5", "x5", "d5", "Fc_y", "Fc_x"];
/// RotorContact parameters that do not change the estimator's model: the
/// unknowns it estimates and the truth integrator's settings.
const NOT_IN_ESTIMATOR_MODEL: [&str; 4] = ["k_s", "mu", "internal_step", "initial_static_sag"];

fn is_rotor_contact(f: &Fmu) -> bool {
    f.description().model.co_simulation.model_identifier == fmu_export::MODEL_IDENTIFIER
        && ROTOR_REALS.iter().all(|n| f.variable(n).is_some())
}

impl Plan {
    /// Loads and resolves `scenario`.
    pub fn new(scenario: Scenario, options: &PlanOptions) -> Result<Plan, HarnessError> {
        let file = &scenario.file;
        file.validate()?;
        let grid = file.grid();
        let mut provided: Vec<ProvidedFmu> = Vec::new();
        let mut loaded: HashMap<PathBuf, (Arc<Fmu>, String)> = HashMap::new();
        let mut builtins: HashMap<String, (Arc<Fmu>, String)> = HashMap::new();
        let mut instances = Vec::new();
        for (i, spec) in file.fmus.iter().enumerate() {
            let (fmu, origin) = if spec.file.starts_with("builtin:") {
                if let Some(hit) = builtins.get(&spec.file) {
                    hit.clone()
                } else {
                    // The rotor FMU is loaded run after run: from the
                    // unpack cache. PDController is built afresh each time.
                    let (p, fmu) = if spec.file == "builtin:RotorContact" {
                        let p = builtin::rotor_fmu(options.rotor_fmu.as_deref())?;
                        let fmu = Fmu::load_cached(&p.path)?;
                        (p, fmu)
                    } else {
                        let p = builtin::pd_controller_fmu()?;
                        let fmu = Fmu::load(&p.path)?;
                        (p, fmu)
                    };
                    let fmu = Arc::new(fmu);
                    let entry = (fmu, format!("{} ({})", spec.file, p.origin));
                    provided.push(p);
                    builtins.insert(spec.file.clone(), entry.clone());
                    entry
                }
            } else {
                let path = resolve(&scenario.base_dir, &spec.file);
                if let Some(hit) = loaded.get(&path) {
                    hit.clone()
                } else {
                    let fmu = Arc::new(Fmu::load(&path)?);
                    let entry = (fmu, path.display().to_string());
                    loaded.insert(path, entry.clone());
                    entry
                }
            };
            let mut settings = Vec::new();
            for (table, values) in [("parameters", &spec.parameters), ("start", &spec.start)] {
                for (name, value) in values {
                    let field = format!("fmu[{i}].{table}.{name}");
                    let v = variable(&fmu, &spec.name, name, &field)?;
                    if table == "parameters" && v.causality != Causality::Parameter {
                        return Err(HarnessError::setting(
                            field,
                            value.to_string(),
                            format!(
                                "a variable with causality parameter; `{name}` has causality {} (put inputs and other start values under `start`)",
                                v.causality.as_str()
                            ),
                        ));
                    }
                    if !fmu::settable_before_init(v) {
                        return Err(HarnessError::setting(
                            field,
                            value.to_string(),
                            format!(
                                "a variable that may be set before initialisation; `{name}` is {} {} without an exact or approx start",
                                v.causality.as_str(),
                                v.variability.as_str()
                            ),
                        ));
                    }
                    settings.push((v.value_reference, convert(value, v, &field)?));
                }
            }
            instances.push(InstancePlan {
                name: spec.name.clone(),
                fmu,
                origin,
                logging: spec.logging,
                settings,
                reads: Reads::default(),
            });
        }
        // Connections.
        let mut links = Vec::new();
        let mut pending_links = Vec::new();
        for (k, c) in file.connections.iter().enumerate() {
            let (fi, fv) = lookup(&instances, &c.from, &format!("connection[{k}].from"))?;
            let (ti, tv) = lookup(&instances, &c.to, &format!("connection[{k}].to"))?;
            let bad = |reason: String| HarnessError::BadConnection {
                from: c.from.clone(),
                to: c.to.clone(),
                reason,
            };
            if !fmu::is_output(&fv) {
                return Err(bad(format!(
                    "`{}` has causality {}, a connection starts at an output",
                    c.from,
                    fv.causality.as_str()
                )));
            }
            if tv.causality != Causality::Input {
                return Err(bad(format!(
                    "`{}` has causality {}, a connection ends at an input",
                    c.to,
                    tv.causality.as_str()
                )));
            }
            let (ft, tt) = (fmu::base_type(&fv), fmu::base_type(&tv));
            if ft != tt {
                return Err(bad(format!(
                    "`{}` is {} but `{}` is {}: the types must be equal",
                    c.from,
                    fmu::type_name(ft),
                    c.to,
                    fmu::type_name(tt)
                )));
            }
            if ft == BaseType::String {
                return Err(bad("String connections are not supported".into()));
            }
            if fi == ti {
                return Err(bad("both ends are on the same instance (algebraic loop)".into()));
            }
            if let Some(prev) = file.connections[..k].iter().find(|p| p.to == c.to) {
                return Err(bad(format!("`{}` is already connected from `{}`", c.to, prev.from)));
            }
            pending_links.push((fi, ft, fv.value_reference, ti, tv.value_reference, c.clone()));
        }
        for (fi, ft, fvr, ti, tvr, c) in pending_links {
            let from = instances[fi].reads.slot(fi, ft, fvr);
            links.push(Link {
                from,
                to_inst: ti,
                to_vr: tvr,
                from_name: c.from,
                to_name: c.to,
            });
        }

        // The rotor instance for estimators and analysis.
        let rotors: Vec<usize> = (0..instances.len())
            .filter(|&i| is_rotor_contact(&instances[i].fmu))
            .collect();
        // Estimators.
        let mut estimators = Vec::new();
        for (k, spec) in file.estimators.iter().enumerate() {
            let field = format!("estimator[{k}]");
            let Some(ri) = rotor_instance(&instances, &rotors, &spec.rotor, &format!("{field}.rotor"))? else {
                return Err(HarnessError::setting(
                    format!("{field}.rotor"),
                    "(not given)",
                    format!(
                        "the name of the RotorContact instance it observes ({} RotorContact instances)",
                        rotors.len()
                    ),
                ));
            };
            let rname = instances[ri].name.clone();
            let names = spec.measurements.clone().unwrap_or_else(|| {
                rotor_model::presets::PAPER_SENSOR_NODES
                    .iter()
                    .flat_map(|n| [format!("{rname}.y{n}"), format!("{rname}.x{n}")])
                    .collect()
            });
            let mut measurements = Vec::new();
            for (j, m) in names.iter().enumerate() {
                let f = format!("{field}.measurements[{j}]");
                let (mi, mv) = lookup(&instances, m, &f)?;
                if fmu::base_type(&mv) != BaseType::Real || !fmu::is_output(&mv) {
                    return Err(HarnessError::setting(
                        f,
                        format!("\"{m}\""),
                        format!(
                            "a Real output; `{m}` is a {} {}",
                            fmu::type_name(fmu::base_type(&mv)),
                            mv.causality.as_str()
                        ),
                    ));
                }
                measurements.push(instances[mi].reads.slot(mi, BaseType::Real, mv.value_reference));
            }
            let config = match &spec.model {
                Some(table) => {
                    let text = toml::to_string(table).expect("a TOML table serialises");
                    rotor_model::RotorConfig::from_toml_str(&text)?
                }
                None => {
                    let spec_fmu = &file.fmus[ri];
                    if let Some(p) = spec_fmu
                        .parameters
                        .keys()
                        .find(|p| !NOT_IN_ESTIMATOR_MODEL.contains(&p.as_str()))
                    {
                        return Err(HarnessError::setting(
                            format!("{field}.model"),
                            "(not given)",
                            format!(
                                "a rotor_model::RotorConfig table: `{rname}` overrides `{p}`, which changes the estimator's model \
                                 (only {} may differ from the defaults without one)",
                                NOT_IN_ESTIMATOR_MODEL.join(", ")
                            ),
                        ));
                    }
                    let (mut cfg, _) = fmu_export::rotor_settings(&fmu_export::Values::start(), 0.0).map_err(|e| {
                        HarnessError::Estimator {
                            name: spec.name.clone(),
                            reason: e.to_string(),
                        }
                    })?;
                    // The estimator knows no external force (ekf takes an
                    // unknown one as zero); without the FMU's F_ext input
                    // column the model is exactly rotor_model::presets::paper(),
                    // the default of `rotorsim estimate` too.
                    cfg.external_force = None;
                    cfg
                }
            };
            let rotor = rotor_model::Rotor::new(config)?;
            let settings = EkfEstimator::settings(spec.kind, &spec.settings, spec.noise_std, grid.step, &field)?;
            let mhe = EkfEstimator::mhe_settings(spec.kind, &spec.settings, &field)?;
            // ekf names the setting by its own path (`substeps`); the
            // scenario's is `estimator[i].settings.substeps`.
            let est = EkfEstimator::with_mhe(&rotor, settings, mhe).map_err(|e| match e {
                HarnessError::Ekf(ekf::EkfError::BadSetting { name, value, reason }) => {
                    HarnessError::setting(format!("{field}.settings.{name}"), value, reason)
                }
                other => other,
            })?;
            if est.channels().len() != measurements.len() {
                return Err(HarnessError::setting(
                    format!("{field}.measurements"),
                    format!("{names:?}"),
                    format!(
                        "{} names, one per channel of the estimator ({})",
                        est.channels().len(),
                        est.channels().join(", ")
                    ),
                ));
            }
            let truth = ["Fc_y", "Fc_x"].map(|n| {
                let vr = instances[ri]
                    .fmu
                    .variable(n)
                    .expect("checked by is_rotor_contact")
                    .value_reference;
                instances[ri].reads.slot(ri, BaseType::Real, vr)
            });
            estimators.push(EstimatorPlan {
                name: spec.name.clone(),
                kind: spec.kind,
                estimator: Box::new(est),
                measurements,
                measurement_names: names,
                noise_std: spec.noise_std,
                seed: spec.seed,
                truth,
            });
        }

        // Columns.
        let mut columns = Vec::new();
        match &file.record.variables {
            Some(list) => {
                for (j, full) in list.iter().enumerate() {
                    let f = format!("record.variables[{j}]");
                    let (i, v) = lookup(&instances, full, &f)?;
                    let ty = fmu::base_type(&v);
                    if ty == BaseType::String {
                        return Err(HarnessError::setting(
                            f,
                            format!("\"{full}\""),
                            "a Real, Integer or Boolean variable (CSV columns are numbers)",
                        ));
                    }
                    let slot = instances[i].reads.slot(i, ty, v.value_reference);
                    columns.push((full.clone(), Column::Var(slot)));
                }
            }
            None => {
                for (i, inst) in instances.iter_mut().enumerate() {
                    let fmu = Arc::clone(&inst.fmu);
                    let outputs = fmu
                        .description()
                        .model
                        .variables
                        .iter()
                        .filter(|v| fmu::is_output(v) && fmu::base_type(v) != BaseType::String);
                    for v in outputs {
                        let slot = inst.reads.slot(i, fmu::base_type(v), v.value_reference);
                        columns.push((format!("{}.{}", inst.name, v.name), Column::Var(slot)));
                    }
                }
            }
        }
        if file.record.estimates {
            for (e, est) in estimators.iter().enumerate() {
                for (w, c) in Estimate::COLUMNS.iter().enumerate() {
                    columns.push((format!("{}.{c}", est.name), Column::Estimate { est: e, which: w }));
                }
            }
        }
        if file.record.measurements {
            for (e, est) in estimators.iter().enumerate() {
                for (c, m) in est.measurement_names.iter().enumerate() {
                    columns.push((
                        format!("{}.z.{m}", est.name),
                        Column::Measurement { est: e, channel: c },
                    ));
                }
            }
        }
        let mut seen = std::collections::HashSet::new();
        for (name, _) in &columns {
            if !seen.insert(name.clone()) {
                return Err(HarnessError::setting(
                    "record.variables",
                    format!("\"{name}\""),
                    "each column once",
                ));
            }
        }

        // Analysis.
        let analysis = match rotor_instance(&instances, &rotors, &file.analysis.rotor, "analysis.rotor")? {
            None => None,
            Some(ri) => {
                let f = Arc::clone(&instances[ri].fmu);
                let vr = |n: &str| f.variable(n).expect("checked by is_rotor_contact").value_reference;
                let reals = ROTOR_REALS.map(|n| instances[ri].reads.slot(ri, BaseType::Real, vr(n)));
                let contact = match f.variable("contact") {
                    Some(v) if fmu::base_type(v) == BaseType::Boolean => {
                        instances[ri].reads.slot(ri, BaseType::Boolean, v.value_reference)
                    }
                    _ => {
                        return Err(HarnessError::setting(
                            "analysis.rotor",
                            instances[ri].name.clone(),
                            "a RotorContact instance with the Boolean output `contact`",
                        ));
                    }
                };
                let r0_vr = f
                    .variable("r0")
                    .ok_or_else(|| {
                        HarnessError::setting(
                            "analysis.rotor",
                            instances[ri].name.clone(),
                            "a RotorContact instance with the parameter `r0`",
                        )
                    })?
                    .value_reference;
                Some(AnalysisPlan {
                    rotor: instances[ri].name.clone(),
                    reals,
                    contact,
                    r0_vr,
                    inst: ri,
                    plots: file.analysis.plots,
                })
            }
        };

        Ok(Plan {
            algorithm: file.experiment.algorithm,
            grid,
            scenario,
            instances,
            links,
            estimators,
            columns,
            analysis,
            _provided: provided,
        })
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The CSV header after `time`.
    pub fn column_names(&self) -> Vec<String> {
        self.columns.iter().map(|(n, _)| n.clone()).collect()
    }

    /// The communication grid.
    pub fn grid(&self) -> Grid {
        self.grid
    }
}

fn index_of(instances: &[InstancePlan], name: &str, field: &str) -> Result<usize, HarnessError> {
    instances
        .iter()
        .position(|i| i.name == name)
        .ok_or_else(|| HarnessError::UnknownInstance {
            field: field.to_owned(),
            name: name.to_owned(),
            defined: instances.iter().map(|i| i.name.as_str()).collect::<Vec<_>>().join(", "),
        })
}

/// (instance, variable) of "instance.variable".
fn lookup(instances: &[InstancePlan], full: &str, field: &str) -> Result<(usize, ScalarVariable), HarnessError> {
    let (inst, var) = split_name(full)
        .ok_or_else(|| HarnessError::setting(field, format!("\"{full}\""), "`instance.variable`, e.g. `rotor.y5`"))?;
    let i = index_of(instances, inst, field)?;
    let v = variable(&instances[i].fmu, inst, var, field)?.clone();
    Ok((i, v))
}

/// The rotor instance for estimators and analysis: `explicit`, else the
/// only RotorContact instance.
fn rotor_instance(
    instances: &[InstancePlan],
    rotors: &[usize],
    explicit: &Option<String>,
    field: &str,
) -> Result<Option<usize>, HarnessError> {
    match explicit {
        Some(name) => {
            let i = index_of(instances, name, field)?;
            if !is_rotor_contact(&instances[i].fmu) {
                return Err(HarnessError::setting(
                    field,
                    format!("\"{name}\""),
                    format!(
                        "a RotorContact instance (with outputs {}); `{name}` is {}",
                        ROTOR_REALS.join(", "),
                        instances[i].fmu.description().model.model_name
                    ),
                ));
            }
            Ok(Some(i))
        }
        None => Ok((rotors.len() == 1).then(|| rotors[0])),
    }
}

fn resolve(base: &Path, file: &str) -> PathBuf {
    let p = Path::new(file);
    if p.is_absolute() { p.to_owned() } else { base.join(p) }
}

fn variable<'a>(fmu: &'a Fmu, instance: &str, name: &str, field: &str) -> Result<&'a ScalarVariable, HarnessError> {
    fmu.variable(name).ok_or_else(|| HarnessError::UnknownVariable {
        field: field.to_owned(),
        instance: instance.to_owned(),
        name: name.to_owned(),
        hint: fmu
            .closest_name(name)
            .map(|c| format!("; did you mean `{c}`?"))
            .unwrap_or_default(),
    })
}

/// A TOML value as a value of `v`'s type.
fn convert(value: &toml::Value, v: &ScalarVariable, field: &str) -> Result<Value, HarnessError> {
    let ty = fmu::base_type(v);
    let got = match (ty, value) {
        (BaseType::Real, toml::Value::Float(x)) => Some(Value::Real(*x)),
        (BaseType::Real, toml::Value::Integer(i)) => Some(Value::Real(*i as f64)),
        (BaseType::Integer, toml::Value::Integer(i)) => i32::try_from(*i).ok().map(Value::Integer),
        (BaseType::Boolean, toml::Value::Boolean(b)) => Some(Value::Boolean(*b)),
        (BaseType::String, toml::Value::String(s)) => Some(Value::String(s.clone())),
        _ => None,
    };
    let allowed = match ty {
        BaseType::Real => "a number (the variable is Real)",
        BaseType::Integer => "an integer in the 32-bit range (the variable is Integer)",
        BaseType::Boolean => "true or false (the variable is Boolean)",
        BaseType::String => "a string (the variable is String)",
    };
    got.ok_or_else(|| HarnessError::setting(field, value.to_string(), allowed))
}
