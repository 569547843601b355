//! A `modelDescription.xml` of FMI 2.0 as data, its rules, and its writer.
//!
//! The writer emits only what FMI 2.0 defines and what the `fmi` crate 0.8
//! parses: no `canHandleMultipleSetPerTimeInstant` (a Model Exchange
//! attribute) and no `<Annotations>` inside a `ScalarVariable`.
//!
//! [`ModelDescription::outputs`] and [`ModelDescription::initial_unknowns`]
//! derive `<ModelStructure>` from the variables by the rules of §2.2.8, so
//! the structure cannot disagree with the variable list.

use std::collections::HashSet;
use std::fmt::Write as _;

use sha2::{Digest, Sha256};

use super::SlaveState;

/// `causality` of a ScalarVariable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Causality {
    Parameter,
    CalculatedParameter,
    Input,
    Output,
    Local,
    Independent,
}

impl Causality {
    /// The XML spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Parameter => "parameter",
            Self::CalculatedParameter => "calculatedParameter",
            Self::Input => "input",
            Self::Output => "output",
            Self::Local => "local",
            Self::Independent => "independent",
        }
    }
}

/// `variability` of a ScalarVariable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Variability {
    Constant,
    Fixed,
    Tunable,
    Discrete,
    Continuous,
}

impl Variability {
    /// The XML spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Constant => "constant",
            Self::Fixed => "fixed",
            Self::Tunable => "tunable",
            Self::Discrete => "discrete",
            Self::Continuous => "continuous",
        }
    }
}

/// `initial` of a ScalarVariable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Initial {
    Exact,
    Approx,
    Calculated,
}

impl Initial {
    /// The XML spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Exact => "exact",
            Self::Approx => "approx",
            Self::Calculated => "calculated",
        }
    }
}

/// The four base types of FMI 2.0 (Enumeration is not used here).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BaseType {
    Real,
    Integer,
    Boolean,
    String,
}

/// The type element of a ScalarVariable with its attributes.
#[derive(Debug, Clone, PartialEq)]
pub enum VariableType {
    Real {
        start: Option<f64>,
        /// Name of a unit of `<UnitDefinitions>`.
        unit: Option<String>,
        min: Option<f64>,
        max: Option<f64>,
    },
    Integer {
        start: Option<i32>,
        min: Option<i32>,
        max: Option<i32>,
    },
    Boolean {
        start: Option<bool>,
    },
    String {
        start: Option<String>,
    },
}

impl VariableType {
    /// The base type.
    pub fn base_type(&self) -> BaseType {
        match self {
            Self::Real { .. } => BaseType::Real,
            Self::Integer { .. } => BaseType::Integer,
            Self::Boolean { .. } => BaseType::Boolean,
            Self::String { .. } => BaseType::String,
        }
    }

    fn has_start(&self) -> bool {
        match self {
            Self::Real { start, .. } => start.is_some(),
            Self::Integer { start, .. } => start.is_some(),
            Self::Boolean { start } => start.is_some(),
            Self::String { start } => start.is_some(),
        }
    }
}

/// One `<ScalarVariable>`.
#[derive(Debug, Clone, PartialEq)]
pub struct ScalarVariable {
    pub name: String,
    pub value_reference: u32,
    pub description: String,
    pub causality: Causality,
    pub variability: Variability,
    /// `None` writes no attribute; [`ScalarVariable::effective_initial`]
    /// gives the default of the standard's table.
    pub initial: Option<Initial>,
    pub ty: VariableType,
}

impl ScalarVariable {
    /// `initial` as given or, if absent, the default of FMI 2.0 §2.2.7's
    /// table; `None` where the attribute is not allowed (inputs and the
    /// independent variable).
    pub fn effective_initial(&self) -> Option<Initial> {
        if let Some(i) = self.initial {
            return Some(i);
        }
        use Causality as C;
        use Variability as V;
        match (self.causality, self.variability) {
            (C::Input | C::Independent, _) => None,
            (_, V::Constant) => Some(Initial::Exact),
            (C::Parameter, _) => Some(Initial::Exact),
            (C::CalculatedParameter, _) => Some(Initial::Calculated),
            (C::Output | C::Local, _) => Some(Initial::Calculated),
        }
    }

    /// Whether `fmi2Set*` may set this variable in `state` (FMI 2.0 §4.2.4,
    /// footnotes 1–3 of the state table).
    pub fn settable_in(&self, state: SlaveState) -> bool {
        let initial = self.effective_initial();
        let input = self.causality == Causality::Input;
        match state {
            SlaveState::Instantiated => {
                input
                    || (self.variability != Variability::Constant
                        && matches!(initial, Some(Initial::Exact | Initial::Approx)))
            }
            SlaveState::InitializationMode => {
                input || (self.variability != Variability::Constant && initial == Some(Initial::Exact))
            }
            SlaveState::StepComplete => {
                input || (self.causality == Causality::Parameter && self.variability == Variability::Tunable)
            }
            _ => false,
        }
    }
}

/// One `<Unit>` with its `<BaseUnit>` exponents (SI: kg, m, s, A, K, mol,
/// cd, rad) and `factor`; `offset` is always 0 here.
#[derive(Debug, Clone, PartialEq)]
pub struct Unit {
    pub name: String,
    pub kg: i32,
    pub m: i32,
    pub s: i32,
    pub a: i32,
    pub k: i32,
    pub mol: i32,
    pub cd: i32,
    pub rad: i32,
    pub factor: f64,
}

impl Unit {
    /// A unit with factor 1 and the exponents (kg, m, s, rad).
    pub fn si(name: &str, kg: i32, m: i32, s: i32, rad: i32) -> Self {
        Self {
            name: name.to_owned(),
            kg,
            m,
            s,
            a: 0,
            k: 0,
            mol: 0,
            cd: 0,
            rad,
            factor: 1.0,
        }
    }
}

/// The `<CoSimulation>` element.
#[derive(Debug, Clone, PartialEq)]
pub struct CoSimulation {
    pub model_identifier: String,
    pub needs_execution_tool: bool,
    pub can_handle_variable_communication_step_size: bool,
    pub can_interpolate_inputs: bool,
    pub max_output_derivative_order: u32,
    pub can_run_asynchronuously: bool,
    pub can_be_instantiated_only_once_per_process: bool,
    pub can_not_use_memory_management_functions: bool,
    pub can_get_and_set_fmu_state: bool,
    pub can_serialize_fmu_state: bool,
    pub provides_directional_derivative: bool,
}

/// The `<DefaultExperiment>` element.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DefaultExperiment {
    pub start_time: Option<f64>,
    pub stop_time: Option<f64>,
    pub tolerance: Option<f64>,
    pub step_size: Option<f64>,
}

/// A whole `modelDescription.xml` for a Co-Simulation FMU.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelDescription {
    pub model_name: String,
    /// The GUID, written as is; see [`ModelDescription::with_content_guid`].
    pub guid: String,
    pub description: String,
    pub author: String,
    pub version: String,
    pub generation_tool: String,
    pub co_simulation: CoSimulation,
    pub units: Vec<Unit>,
    /// (name, description) of each `<Category>`.
    pub log_categories: Vec<(String, String)>,
    pub default_experiment: Option<DefaultExperiment>,
    pub variables: Vec<ScalarVariable>,
}

/// A broken rule of FMI 2.0, found by [`ModelDescription::validate`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("modelDescription: variable `{variable}`: {problem}")]
pub struct DescriptionError {
    pub variable: String,
    pub problem: String,
}

impl ModelDescription {
    /// 1-based indices of all outputs, in variable order (§2.2.8
    /// `<Outputs>`).
    pub fn outputs(&self) -> Vec<usize> {
        self.indices(|v| v.causality == Causality::Output)
    }

    /// 1-based indices of the InitialUnknowns of a Co-Simulation FMU
    /// (§2.2.8): every output with initial = approx or calculated, and every
    /// calculated parameter. (The third group, continuous-time states and
    /// their derivatives, exists only in Model Exchange.)
    pub fn initial_unknowns(&self) -> Vec<usize> {
        self.indices(|v| {
            (v.causality == Causality::Output
                && matches!(v.effective_initial(), Some(Initial::Approx | Initial::Calculated)))
                || v.causality == Causality::CalculatedParameter
        })
    }

    fn indices(&self, pred: impl Fn(&ScalarVariable) -> bool) -> Vec<usize> {
        self.variables
            .iter()
            .enumerate()
            .filter(|(_, v)| pred(v))
            .map(|(i, _)| i + 1)
            .collect()
    }

    /// Checks the rules of FMI 2.0 §2.2.7 that a generator can break:
    /// unique names, unique value references per base type, the allowed
    /// combinations of causality, variability and initial, start values
    /// where required and only there, min ≤ start ≤ max, defined units, and
    /// at most one independent variable.
    pub fn validate(&self) -> Result<(), DescriptionError> {
        let err = |v: &ScalarVariable, p: String| DescriptionError {
            variable: v.name.clone(),
            problem: p,
        };
        let mut names = HashSet::new();
        let mut refs = HashSet::new();
        let units: HashSet<&str> = self.units.iter().map(|u| u.name.as_str()).collect();
        let mut independents = 0;
        for v in &self.variables {
            if v.name.is_empty() || !names.insert(v.name.as_str()) {
                return Err(err(v, "the name is empty or not unique".into()));
            }
            if !refs.insert((v.ty.base_type(), v.value_reference)) {
                return Err(err(v, format!("value reference {} is used twice", v.value_reference)));
            }
            use Causality as C;
            use Variability as V;
            let combination_ok = match v.variability {
                V::Constant => matches!(v.causality, C::Output | C::Local),
                V::Fixed | V::Tunable => matches!(v.causality, C::Parameter | C::CalculatedParameter | C::Local),
                V::Discrete => matches!(v.causality, C::Input | C::Output | C::Local),
                V::Continuous => {
                    matches!(v.causality, C::Input | C::Output | C::Local | C::Independent)
                        && v.ty.base_type() == BaseType::Real
                }
            };
            if !combination_ok {
                return Err(err(
                    v,
                    format!(
                        "causality=\"{}\" with variability=\"{}\" is not allowed for this type",
                        v.causality.as_str(),
                        v.variability.as_str()
                    ),
                ));
            }
            if let Some(i) = v.initial {
                let allowed = match (v.causality, v.variability) {
                    (C::Input | C::Independent, _) => &[][..],
                    (_, V::Constant) => &[Initial::Exact][..],
                    (C::Parameter, _) => &[Initial::Exact][..],
                    (C::CalculatedParameter, _) => &[Initial::Approx, Initial::Calculated][..],
                    (C::Local, V::Fixed | V::Tunable) => &[Initial::Approx, Initial::Calculated][..],
                    (C::Output | C::Local, _) => &[Initial::Exact, Initial::Approx, Initial::Calculated][..],
                };
                if !allowed.contains(&i) {
                    return Err(err(v, format!("initial=\"{}\" is not allowed here", i.as_str())));
                }
            }
            if v.causality == C::Independent {
                independents += 1;
                if v.ty.has_start() {
                    return Err(err(v, "the independent variable must not have a start value".into()));
                }
            }
            let needs_start =
                v.causality == C::Input || matches!(v.effective_initial(), Some(Initial::Exact | Initial::Approx));
            let forbids_start = v.effective_initial() == Some(Initial::Calculated);
            if needs_start && !v.ty.has_start() {
                return Err(err(v, "a start value is required".into()));
            }
            if forbids_start && v.ty.has_start() {
                return Err(err(v, "initial=\"calculated\" must not have a start value".into()));
            }
            match &v.ty {
                VariableType::Real { start, unit, min, max } => {
                    if let Some(u) = unit
                        && !units.contains(u.as_str())
                    {
                        return Err(err(v, format!("unit `{u}` is not in UnitDefinitions")));
                    }
                    check_range(*start, *min, *max).map_err(|p| err(v, p))?;
                }
                VariableType::Integer { start, min, max } => {
                    check_range(start.map(f64::from), min.map(f64::from), max.map(f64::from)).map_err(|p| err(v, p))?;
                }
                _ => {}
            }
        }
        if independents > 1 {
            return Err(DescriptionError {
                variable: "(all)".into(),
                problem: "more than one independent variable".into(),
            });
        }
        Ok(())
    }

    /// The GUID that hashes this description: SHA-256 of the XML written
    /// with an empty `guid`, as `{8-4-4-4-12}` hex. Rebuilding the same
    /// description gives the same GUID; any change to it gives another.
    pub fn content_guid(&self) -> String {
        let mut blank = self.clone();
        blank.guid.clear();
        let digest = Sha256::digest(blank.to_xml().as_bytes());
        let hex: String = digest.iter().take(16).map(|b| format!("{b:02x}")).collect();
        format!(
            "{{{}-{}-{}-{}-{}}}",
            &hex[0..8],
            &hex[8..12],
            &hex[12..16],
            &hex[16..20],
            &hex[20..32]
        )
    }

    /// This description with [`ModelDescription::content_guid`] as its GUID.
    pub fn with_content_guid(mut self) -> Self {
        self.guid = self.content_guid();
        self
    }

    /// The XML text (UTF-8, two-space indentation, `\n` line ends).
    pub fn to_xml(&self) -> String {
        let mut x = String::new();
        let cs = &self.co_simulation;
        x.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
        x.push_str("<fmiModelDescription\n  fmiVersion=\"2.0\"\n");
        attr_line(&mut x, "modelName", &self.model_name);
        attr_line(&mut x, "guid", &self.guid);
        attr_line(&mut x, "description", &self.description);
        attr_line(&mut x, "author", &self.author);
        attr_line(&mut x, "version", &self.version);
        attr_line(&mut x, "generationTool", &self.generation_tool);
        x.push_str("  variableNamingConvention=\"flat\"\n  numberOfEventIndicators=\"0\">\n");
        x.push_str("  <CoSimulation\n");
        attr_line(&mut x, "  modelIdentifier", &cs.model_identifier);
        for (name, value) in [
            ("needsExecutionTool", cs.needs_execution_tool),
            (
                "canHandleVariableCommunicationStepSize",
                cs.can_handle_variable_communication_step_size,
            ),
            ("canInterpolateInputs", cs.can_interpolate_inputs),
            ("canRunAsynchronuously", cs.can_run_asynchronuously),
            (
                "canBeInstantiatedOnlyOncePerProcess",
                cs.can_be_instantiated_only_once_per_process,
            ),
            (
                "canNotUseMemoryManagementFunctions",
                cs.can_not_use_memory_management_functions,
            ),
            ("canGetAndSetFMUstate", cs.can_get_and_set_fmu_state),
            ("canSerializeFMUstate", cs.can_serialize_fmu_state),
            ("providesDirectionalDerivative", cs.provides_directional_derivative),
        ] {
            let _ = writeln!(x, "    {name}=\"{value}\"");
        }
        let _ = writeln!(
            x,
            "    maxOutputDerivativeOrder=\"{}\"/>",
            cs.max_output_derivative_order
        );
        if !self.units.is_empty() {
            x.push_str("  <UnitDefinitions>\n");
            for u in &self.units {
                let _ = write!(x, "    <Unit name=\"{}\">\n      <BaseUnit", escape(&u.name));
                for (n, e) in [
                    ("kg", u.kg),
                    ("m", u.m),
                    ("s", u.s),
                    ("A", u.a),
                    ("K", u.k),
                    ("mol", u.mol),
                    ("cd", u.cd),
                    ("rad", u.rad),
                ] {
                    if e != 0 {
                        let _ = write!(x, " {n}=\"{e}\"");
                    }
                }
                if u.factor != 1.0 {
                    let _ = write!(x, " factor=\"{}\"", real(u.factor));
                }
                x.push_str("/>\n    </Unit>\n");
            }
            x.push_str("  </UnitDefinitions>\n");
        }
        if !self.log_categories.is_empty() {
            x.push_str("  <LogCategories>\n");
            for (name, description) in &self.log_categories {
                let _ = writeln!(
                    x,
                    "    <Category name=\"{}\" description=\"{}\"/>",
                    escape(name),
                    escape(description)
                );
            }
            x.push_str("  </LogCategories>\n");
        }
        if let Some(de) = &self.default_experiment {
            x.push_str("  <DefaultExperiment");
            for (n, v) in [
                ("startTime", de.start_time),
                ("stopTime", de.stop_time),
                ("tolerance", de.tolerance),
                ("stepSize", de.step_size),
            ] {
                if let Some(v) = v {
                    let _ = write!(x, " {n}=\"{}\"", real(v));
                }
            }
            x.push_str("/>\n");
        }
        x.push_str("  <ModelVariables>\n");
        for (i, v) in self.variables.iter().enumerate() {
            let _ = writeln!(x, "    <!-- index {} -->", i + 1);
            let _ = write!(
                x,
                "    <ScalarVariable name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"{}\" variability=\"{}\"",
                escape(&v.name),
                v.value_reference,
                escape(&v.description),
                v.causality.as_str(),
                v.variability.as_str()
            );
            if let Some(i) = v.initial {
                let _ = write!(x, " initial=\"{}\"", i.as_str());
            }
            x.push_str(">\n      ");
            match &v.ty {
                VariableType::Real { start, unit, min, max } => {
                    x.push_str("<Real");
                    if let Some(u) = unit {
                        let _ = write!(x, " unit=\"{}\"", escape(u));
                    }
                    for (n, val) in [("min", min), ("max", max), ("start", start)] {
                        if let Some(val) = val {
                            let _ = write!(x, " {n}=\"{}\"", real(*val));
                        }
                    }
                }
                VariableType::Integer { start, min, max } => {
                    x.push_str("<Integer");
                    for (n, val) in [("min", min), ("max", max), ("start", start)] {
                        if let Some(val) = val {
                            let _ = write!(x, " {n}=\"{val}\"");
                        }
                    }
                }
                VariableType::Boolean { start } => {
                    x.push_str("<Boolean");
                    if let Some(s) = start {
                        let _ = write!(x, " start=\"{s}\"");
                    }
                }
                VariableType::String { start } => {
                    x.push_str("<String");
                    if let Some(s) = start {
                        let _ = write!(x, " start=\"{}\"", escape(s));
                    }
                }
            }
            x.push_str("/>\n    </ScalarVariable>\n");
        }
        x.push_str("  </ModelVariables>\n  <ModelStructure>\n");
        let outputs = self.outputs();
        if !outputs.is_empty() {
            x.push_str("    <Outputs>\n");
            // A Co-Simulation output here is the state at the last
            // communication point: setting an input changes no output until
            // the next fmi2DoStep, so no output depends on an input directly.
            for i in outputs {
                let _ = writeln!(x, "      <Unknown index=\"{i}\" dependencies=\"\"/>");
            }
            x.push_str("    </Outputs>\n");
        }
        let initial = self.initial_unknowns();
        if !initial.is_empty() {
            x.push_str("    <InitialUnknowns>\n");
            // No `dependencies` attribute: each depends on all knowns.
            for i in initial {
                let _ = writeln!(x, "      <Unknown index=\"{i}\"/>");
            }
            x.push_str("    </InitialUnknowns>\n");
        }
        x.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
        x
    }
}

fn check_range(start: Option<f64>, min: Option<f64>, max: Option<f64>) -> Result<(), String> {
    if let (Some(lo), Some(hi)) = (min, max)
        && lo > hi
    {
        return Err(format!("min {lo} > max {hi}"));
    }
    if let Some(s) = start {
        if let Some(lo) = min
            && s < lo
        {
            return Err(format!("start {s} < min {lo}"));
        }
        if let Some(hi) = max
            && s > hi
        {
            return Err(format!("start {s} > max {hi}"));
        }
    }
    Ok(())
}

fn attr_line(x: &mut String, name: &str, value: &str) {
    let _ = writeln!(x, "  {name}=\"{}\"", escape(value));
}

/// Escapes the five XML special characters.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            _ => out.push(c),
        }
    }
    out
}

/// An `xs:double` that parses back to exactly `v`: Rust's shortest
/// round-trip digits, in exponent form outside [1e-3, 1e6).
pub fn real(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || (1e-3..1e6).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn var(
        name: &str,
        vr: u32,
        c: Causality,
        v: Variability,
        i: Option<Initial>,
        start: Option<f64>,
    ) -> ScalarVariable {
        ScalarVariable {
            name: name.into(),
            value_reference: vr,
            description: String::new(),
            causality: c,
            variability: v,
            initial: i,
            ty: VariableType::Real {
                start,
                unit: None,
                min: None,
                max: None,
            },
        }
    }

    fn md(vars: Vec<ScalarVariable>) -> ModelDescription {
        ModelDescription {
            model_name: "M".into(),
            guid: String::new(),
            description: "a <test> & \"quote\"".into(),
            author: String::new(),
            version: "1".into(),
            generation_tool: "t".into(),
            co_simulation: CoSimulation {
                model_identifier: "M".into(),
                needs_execution_tool: false,
                can_handle_variable_communication_step_size: true,
                can_interpolate_inputs: false,
                max_output_derivative_order: 0,
                can_run_asynchronuously: false,
                can_be_instantiated_only_once_per_process: false,
                can_not_use_memory_management_functions: true,
                can_get_and_set_fmu_state: true,
                can_serialize_fmu_state: true,
                provides_directional_derivative: false,
            },
            units: vec![],
            log_categories: vec![],
            default_experiment: None,
            variables: vars,
        }
    }

    #[test]
    fn real_formatting_round_trips() {
        for v in [
            0.0,
            1e-5,
            0.1,
            1.55e-3,
            1.9e11,
            35.0 * std::f64::consts::TAU,
            -3.5,
            1e300,
            5e-324,
        ] {
            let s = real(v);
            assert_eq!(s.parse::<f64>().unwrap().to_bits(), v.to_bits(), "{s}");
        }
    }

    #[test]
    fn structure_follows_2_2_8() {
        use Causality as C;
        use Variability as V;
        let d = md(vec![
            var("time", 0, C::Independent, V::Continuous, None, None),
            var("p", 1, C::Parameter, V::Fixed, Some(Initial::Exact), Some(1.0)),
            var("y", 2, C::Output, V::Continuous, None, None),
            var("cp", 3, C::CalculatedParameter, V::Fixed, None, None),
            var("yc", 4, C::Output, V::Constant, None, Some(2.0)),
            var("ye", 5, C::Output, V::Continuous, Some(Initial::Exact), Some(0.0)),
        ]);
        d.validate().unwrap();
        assert_eq!(d.outputs(), vec![3, 5, 6]);
        assert_eq!(d.initial_unknowns(), vec![3, 4]);
    }

    #[test]
    fn rule_violations_are_found() {
        use Causality as C;
        use Variability as V;
        let bad = [
            vec![var("p", 1, C::Parameter, V::Continuous, None, Some(1.0))],
            vec![var("p", 1, C::Parameter, V::Fixed, None, None)],
            vec![var("y", 1, C::Output, V::Continuous, None, Some(1.0))],
            vec![var("u", 1, C::Input, V::Continuous, None, None)],
            vec![
                var("a", 1, C::Input, V::Continuous, None, Some(0.0)),
                var("a", 2, C::Input, V::Continuous, None, Some(0.0)),
            ],
            vec![
                var("a", 1, C::Input, V::Continuous, None, Some(0.0)),
                var("b", 1, C::Input, V::Continuous, None, Some(0.0)),
            ],
            vec![var(
                "p",
                1,
                C::Parameter,
                V::Fixed,
                Some(Initial::Calculated),
                Some(1.0),
            )],
        ];
        for vars in bad {
            assert!(md(vars.clone()).validate().is_err(), "{vars:?}");
        }
    }

    #[test]
    fn guid_is_a_hash_of_the_content() {
        let a = md(vec![var(
            "p",
            1,
            Causality::Parameter,
            Variability::Fixed,
            None,
            Some(1.0),
        )]);
        let mut b = a.clone();
        assert_eq!(a.content_guid(), b.content_guid());
        b.variables[0].ty = VariableType::Real {
            start: Some(2.0),
            unit: None,
            min: None,
            max: None,
        };
        assert_ne!(a.content_guid(), b.content_guid());
        let g = a.clone().with_content_guid();
        assert_eq!(g.content_guid(), g.guid, "the GUID does not hash itself");
        assert_eq!(g.guid.len(), 38);
        assert!(g.to_xml().contains("a &lt;test&gt; &amp; &quot;quote&quot;"));
    }

    #[test]
    fn settable_follows_the_footnotes() {
        use Causality as C;
        use Variability as V;
        let fixed = var("p", 1, C::Parameter, V::Fixed, None, Some(1.0));
        let tunable = var("q", 2, C::Parameter, V::Tunable, None, Some(1.0));
        let input = var("u", 3, C::Input, V::Continuous, None, Some(0.0));
        let output = var("y", 4, C::Output, V::Continuous, None, None);
        let s = |v: &ScalarVariable| {
            [
                SlaveState::Instantiated,
                SlaveState::InitializationMode,
                SlaveState::StepComplete,
                SlaveState::Terminated,
            ]
            .map(|st| v.settable_in(st))
        };
        assert_eq!(s(&fixed), [true, true, false, false]);
        assert_eq!(s(&tunable), [true, true, true, false]);
        assert_eq!(s(&input), [true, true, true, false]);
        assert_eq!(s(&output), [false, false, false, false]);
    }
}
