//! Reading `modelDescription.xml`: into the shared FMI 2.0 data model of
//! `fmu_export::fmi2::model_description`, and into a sanitised copy that the
//! `fmi` crate 0.8 accepts.
//!
//! The `fmi` crate's FMI 2 schema is strict about attributes and child
//! elements: it rejects legal FMI 2.0 such as `canHandleMultipleSetPerTimeInstant`
//! on `<ModelExchange>` or `<ScalarVariable>`, `<Annotations>` inside a
//! ScalarVariable, and `<VendorAnnotations>`. [`sanitise`] therefore rebuilds
//! the document from a whitelist of exactly what that crate reads (the
//! table `KNOWN` in the source) and drops everything else. The full
//! description, with units and ranges, is read here by [`read`], with a
//! tolerant XML parser (roxmltree), for the harness's own use (variable
//! lookup, type checks, `rotorsim info`).

use std::fmt::Write as _;

use fmu_export::fmi2::model_description::{
    Causality, CoSimulation, DefaultExperiment, Initial, ModelDescription, ScalarVariable, Unit, Variability,
    VariableType, escape,
};

/// What a `modelDescription.xml` says, beyond the shared data model: the
/// parts that the shared model has no field for.
#[derive(Debug, Clone, PartialEq)]
pub struct Description {
    /// The shared FMI 2.0 data model (the same type the exporter writes).
    pub model: ModelDescription,
    /// `fmiVersion` as written.
    pub fmi_version: String,
    /// `generationTool`, if given.
    pub generation_tool: Option<String>,
    /// Whether the description has a `<ModelExchange>` element too.
    pub has_model_exchange: bool,
    /// Value references of variables of type Enumeration (read and written
    /// as Integer, FMI 2.0 §2.2.7; the shared model has no Enumeration type).
    pub enumerations: Vec<u32>,
}

/// Parses a `modelDescription.xml` text. The error is a readable reason,
/// with the line and column where the XML itself is broken.
pub fn read(xml: &str) -> Result<Description, String> {
    let doc = roxmltree::Document::parse(xml).map_err(|e| format!("not well-formed XML: {e}"))?;
    let root = doc.root_element();
    if root.tag_name().name() != "fmiModelDescription" {
        return Err(format!(
            "the root element is <{}>, not <fmiModelDescription>",
            root.tag_name().name()
        ));
    }
    let fmi_version = required(root, "fmiVersion")?.to_owned();
    if !fmi_version.starts_with("2.") {
        return Err(format!("fmiVersion is \"{fmi_version}\": only FMI 2.0 is supported"));
    }
    let model_name = required(root, "modelName")?.to_owned();
    let guid = required(root, "guid")?.to_owned();
    let text = |name: &str| root.attribute(name).unwrap_or_default().to_owned();

    let co_simulation = match child(root, "CoSimulation") {
        Some(cs) => Some(CoSimulation {
            model_identifier: required(cs, "modelIdentifier")?.to_owned(),
            needs_execution_tool: flag(cs, "needsExecutionTool")?,
            can_handle_variable_communication_step_size: flag(cs, "canHandleVariableCommunicationStepSize")?,
            can_interpolate_inputs: flag(cs, "canInterpolateInputs")?,
            max_output_derivative_order: optional::<u32>(cs, "maxOutputDerivativeOrder")?.unwrap_or(0),
            can_run_asynchronuously: flag(cs, "canRunAsynchronuously")?,
            can_be_instantiated_only_once_per_process: flag(cs, "canBeInstantiatedOnlyOncePerProcess")?,
            can_not_use_memory_management_functions: flag(cs, "canNotUseMemoryManagementFunctions")?,
            can_get_and_set_fmu_state: flag(cs, "canGetAndSetFMUstate")?,
            can_serialize_fmu_state: flag(cs, "canSerializeFMUstate")?,
            provides_directional_derivative: flag(cs, "providesDirectionalDerivative")?,
        }),
        None => None,
    };

    let mut units = Vec::new();
    if let Some(defs) = child(root, "UnitDefinitions") {
        for u in defs.children().filter(|n| n.has_tag_name("Unit")) {
            let mut unit = Unit::si(required(u, "name")?, 0, 0, 0, 0);
            if let Some(b) = child(u, "BaseUnit") {
                let e = |name: &str| optional::<i32>(b, name).map(|v| v.unwrap_or(0));
                unit.kg = e("kg")?;
                unit.m = e("m")?;
                unit.s = e("s")?;
                unit.a = e("A")?;
                unit.k = e("K")?;
                unit.mol = e("mol")?;
                unit.cd = e("cd")?;
                unit.rad = e("rad")?;
                unit.factor = optional::<f64>(b, "factor")?.unwrap_or(1.0);
            }
            units.push(unit);
        }
    }

    let mut log_categories = Vec::new();
    if let Some(cats) = child(root, "LogCategories") {
        for c in cats.children().filter(|n| n.has_tag_name("Category")) {
            log_categories.push((
                required(c, "name")?.to_owned(),
                c.attribute("description").unwrap_or_default().to_owned(),
            ));
        }
    }

    let default_experiment = match child(root, "DefaultExperiment") {
        Some(d) => Some(DefaultExperiment {
            start_time: optional(d, "startTime")?,
            stop_time: optional(d, "stopTime")?,
            tolerance: optional(d, "tolerance")?,
            step_size: optional(d, "stepSize")?,
        }),
        None => None,
    };

    let mut variables = Vec::new();
    let mut enumerations = Vec::new();
    let vars = child(root, "ModelVariables").ok_or("there is no <ModelVariables> element")?;
    for (i, sv) in vars.children().filter(|n| n.has_tag_name("ScalarVariable")).enumerate() {
        let var = scalar_variable(sv, &mut enumerations).map_err(|e| {
            let name = sv.attribute("name").unwrap_or("?");
            format!("ScalarVariable {} (`{name}`): {e}", i + 1)
        })?;
        variables.push(var);
    }

    let model = ModelDescription {
        model_name,
        guid,
        description: text("description"),
        author: text("author"),
        version: text("version"),
        generation_tool: text("generationTool"),
        // A description without <CoSimulation> is reported by the loader,
        // which knows the file name; the placeholder never reaches a caller.
        co_simulation: co_simulation.clone().unwrap_or(CoSimulation {
            model_identifier: String::new(),
            needs_execution_tool: false,
            can_handle_variable_communication_step_size: false,
            can_interpolate_inputs: false,
            max_output_derivative_order: 0,
            can_run_asynchronuously: false,
            can_be_instantiated_only_once_per_process: false,
            can_not_use_memory_management_functions: false,
            can_get_and_set_fmu_state: false,
            can_serialize_fmu_state: false,
            provides_directional_derivative: false,
        }),
        units,
        log_categories,
        default_experiment,
        variables,
    };
    if co_simulation.is_none() {
        return Err(NO_COSIM.to_owned());
    }
    Ok(Description {
        model,
        fmi_version,
        generation_tool: root.attribute("generationTool").map(str::to_owned),
        has_model_exchange: child(root, "ModelExchange").is_some(),
        enumerations,
    })
}

/// The reason [`read`] gives for a description without `<CoSimulation>`.
pub const NO_COSIM: &str = "there is no <CoSimulation> element";

fn scalar_variable(sv: roxmltree::Node, enumerations: &mut Vec<u32>) -> Result<ScalarVariable, String> {
    let name = required(sv, "name")?.to_owned();
    let value_reference = parse::<u32>(required(sv, "valueReference")?, "valueReference")?;
    let causality = match sv.attribute("causality").unwrap_or("local") {
        "parameter" => Causality::Parameter,
        "calculatedParameter" => Causality::CalculatedParameter,
        "input" => Causality::Input,
        "output" => Causality::Output,
        "local" => Causality::Local,
        "independent" => Causality::Independent,
        other => return Err(format!("unknown causality \"{other}\"")),
    };
    let variability = match sv.attribute("variability").unwrap_or("continuous") {
        "constant" => Variability::Constant,
        "fixed" => Variability::Fixed,
        "tunable" => Variability::Tunable,
        "discrete" => Variability::Discrete,
        "continuous" => Variability::Continuous,
        other => return Err(format!("unknown variability \"{other}\"")),
    };
    let initial = match sv.attribute("initial") {
        None => None,
        Some("exact") => Some(Initial::Exact),
        Some("approx") => Some(Initial::Approx),
        Some("calculated") => Some(Initial::Calculated),
        Some(other) => return Err(format!("unknown initial \"{other}\"")),
    };
    let ty_node = sv
        .children()
        .find(|n| n.is_element() && TYPES.contains(&n.tag_name().name()))
        .ok_or("no type element (Real, Integer, Boolean, String or Enumeration)")?;
    let ty = match ty_node.tag_name().name() {
        "Real" => VariableType::Real {
            start: optional(ty_node, "start")?,
            unit: ty_node.attribute("unit").map(str::to_owned),
            min: optional(ty_node, "min")?,
            max: optional(ty_node, "max")?,
        },
        "Integer" | "Enumeration" => {
            if ty_node.has_tag_name("Enumeration") {
                enumerations.push(value_reference);
            }
            VariableType::Integer {
                start: optional(ty_node, "start")?,
                min: optional(ty_node, "min")?,
                max: optional(ty_node, "max")?,
            }
        }
        "Boolean" => VariableType::Boolean {
            start: match ty_node.attribute("start") {
                None => None,
                Some(s) => Some(boolean(s).ok_or_else(|| format!("start = \"{s}\" is not an xs:boolean"))?),
            },
        },
        _ => VariableType::String {
            start: ty_node.attribute("start").map(str::to_owned),
        },
    };
    Ok(ScalarVariable {
        name,
        value_reference,
        description: sv.attribute("description").unwrap_or_default().to_owned(),
        causality,
        variability,
        initial,
        ty,
    })
}

const TYPES: [&str; 5] = ["Real", "Integer", "Boolean", "String", "Enumeration"];

fn child<'a, 'i>(node: roxmltree::Node<'a, 'i>, tag: &str) -> Option<roxmltree::Node<'a, 'i>> {
    node.children().find(|n| n.has_tag_name(tag))
}

fn required<'a>(node: roxmltree::Node<'a, '_>, name: &str) -> Result<&'a str, String> {
    node.attribute(name)
        .ok_or_else(|| format!("<{}> has no `{name}` attribute", node.tag_name().name()))
}

fn parse<T: std::str::FromStr>(s: &str, name: &str) -> Result<T, String> {
    s.trim()
        .parse()
        .map_err(|_| format!("`{name}` = \"{s}\" is not a valid {}", std::any::type_name::<T>()))
}

fn optional<T: std::str::FromStr>(node: roxmltree::Node, name: &str) -> Result<Option<T>, String> {
    node.attribute(name).map(|s| parse(s, name)).transpose()
}

/// `xs:boolean`: true, false, 1 or 0.
fn boolean(s: &str) -> Option<bool> {
    match s.trim() {
        "true" | "1" => Some(true),
        "false" | "0" => Some(false),
        _ => None,
    }
}

fn flag(node: roxmltree::Node, name: &str) -> Result<bool, String> {
    match node.attribute(name) {
        None => Ok(false),
        Some(s) => boolean(s).ok_or_else(|| format!("`{name}` = \"{s}\" is not an xs:boolean")),
    }
}

/// Per element: the attributes and children that the `fmi` crate 0.8 reads.
/// Everything else is legal FMI 2.0 that the crate does not know (or would
/// reject), and is left out of the sanitised copy.
const KNOWN: &[(&str, &[&str], &[&str])] = &[
    (
        "fmiModelDescription",
        &[
            "fmiVersion",
            "modelName",
            "guid",
            "description",
            "author",
            "version",
            "copyright",
            "license",
            "generationTool",
            "generationDateAndTime",
            "variableNamingConvention",
            "numberOfEventIndicators",
        ],
        &[
            "ModelExchange",
            "CoSimulation",
            "LogCategories",
            "DefaultExperiment",
            "UnitDefinitions",
            "TypeDefinitions",
            "ModelVariables",
            "ModelStructure",
        ],
    ),
    (
        "ModelExchange",
        &[
            "modelIdentifier",
            "needsExecutionTool",
            "completedIntegratorStepNotNeeded",
            "canBeInstantiatedOnlyOncePerProcess",
            "canNotUseMemoryManagementFunctions",
            "canGetAndSetFMUstate",
            "canSerializeFMUstate",
            "providesDirectionalDerivative",
        ],
        &["SourceFiles"],
    ),
    (
        "CoSimulation",
        &[
            "modelIdentifier",
            "needsExecutionTool",
            "canHandleVariableCommunicationStepSize",
            "canInterpolateInputs",
            "maxOutputDerivativeOrder",
            "canRunAsynchronuously",
            "canBeInstantiatedOnlyOncePerProcess",
            "canNotUseMemoryManagementFunctions",
            "canGetAndSetFMUstate",
            "canSerializeFMUstate",
            "providesDirectionalDerivative",
        ],
        &["SourceFiles"],
    ),
    ("SourceFiles", &[], &["File"]),
    ("File", &["name"], &[]),
    ("LogCategories", &[], &["Category"]),
    ("Category", &["name", "description"], &[]),
    (
        "DefaultExperiment",
        &["startTime", "stopTime", "tolerance", "stepSize"],
        &[],
    ),
    ("UnitDefinitions", &[], &["Unit"]),
    ("Unit", &["name"], &["BaseUnit", "DisplayUnit"]),
    (
        "BaseUnit",
        &["kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset"],
        &[],
    ),
    ("DisplayUnit", &["name", "factor", "offset"], &[]),
    ("TypeDefinitions", &[], &["SimpleType"]),
    ("SimpleType", &["name", "description"], &TYPES),
    ("ModelVariables", &[], &["ScalarVariable"]),
    (
        "ScalarVariable",
        &[
            "name",
            "valueReference",
            "description",
            "causality",
            "variability",
            "initial",
        ],
        &TYPES,
    ),
    ("Real", &["declaredType", "start", "derivative", "reinit"], &[]),
    ("Integer", &["declaredType", "start"], &[]),
    ("Boolean", &["declaredType", "start"], &[]),
    ("String", &[], &[]),
    ("Enumeration", &[], &[]),
    ("ModelStructure", &[], &["Outputs", "Derivatives", "InitialUnknowns"]),
    ("Outputs", &[], &["Unknown"]),
    ("Derivatives", &[], &["Unknown"]),
    ("InitialUnknowns", &[], &["Unknown"]),
    ("Unknown", &["index", "dependencies", "dependenciesKind"], &[]),
];

/// A copy of `xml` that holds only what the `fmi` crate 0.8 parses (the
/// whitelist `KNOWN` in the source); xs:boolean values 1/0 become
/// true/false.
pub fn sanitise(xml: &str) -> Result<String, String> {
    let doc = roxmltree::Document::parse(xml).map_err(|e| format!("not well-formed XML: {e}"))?;
    let mut out = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    write_element(doc.root_element(), &mut out);
    Ok(out)
}

fn write_element(node: roxmltree::Node, out: &mut String) {
    let tag = node.tag_name().name();
    let Some((_, attrs, children)) = KNOWN.iter().find(|(t, _, _)| *t == tag) else {
        return;
    };
    let _ = write!(out, "<{tag}");
    for a in node.attributes() {
        if attrs.contains(&a.name()) {
            let v = match (tag, a.value()) {
                // `reinit`, `needsExecutionTool`, … are xs:boolean, which
                // allows 1 and 0; the crate's parser wants true / false.
                (_, "1") if is_flag(tag, a.name()) => "true",
                (_, "0") if is_flag(tag, a.name()) => "false",
                (_, v) => v,
            };
            let _ = write!(out, " {}=\"{}\"", a.name(), escape(v));
        }
    }
    let kids: Vec<_> = node
        .children()
        .filter(|n| n.is_element() && children.contains(&n.tag_name().name()))
        .collect();
    if kids.is_empty() {
        out.push_str("/>\n");
    } else {
        out.push_str(">\n");
        for k in kids {
            write_element(k, out);
        }
        let _ = writeln!(out, "</{tag}>");
    }
}

fn is_flag(tag: &str, attr: &str) -> bool {
    matches!(
        (tag, attr),
        ("ModelExchange" | "CoSimulation", a) if a.starts_with("can") || a.starts_with("needs")
            || a.starts_with("provides") || a.starts_with("completed")
    ) || (tag == "Real" && attr == "reinit")
        || (tag == "Boolean" && attr == "start")
}

#[cfg(test)]
mod tests {
    use super::*;

    const LEGAL: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="M" guid="{g}" generationTool="T">
  <ModelExchange modelIdentifier="M" canHandleMultipleSetPerTimeInstant="true"/>
  <CoSimulation modelIdentifier="M" canHandleVariableCommunicationStepSize="1" canGetAndSetFMUstate="true"/>
  <UnitDefinitions><Unit name="m"><BaseUnit m="1"/></Unit></UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="1" causality="output" canHandleMultipleSetPerTimeInstant="false">
      <Real unit="m" min="-1" max="1"/>
      <Annotations><Tool name="t"><a/></Tool></Annotations>
    </ScalarVariable>
    <ScalarVariable name="n" valueReference="2" causality="parameter" variability="fixed">
      <Integer start="3"/>
    </ScalarVariable>
    <ScalarVariable name="b" valueReference="3" causality="input"><Boolean start="1"/></ScalarVariable>
    <ScalarVariable name="e" valueReference="4" causality="parameter" variability="fixed">
      <Enumeration declaredType="E" start="2"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="1" dependencies=""/></Outputs></ModelStructure>
  <VendorAnnotations><Tool name="t"/></VendorAnnotations>
</fmiModelDescription>"#;

    #[test]
    fn fmi_crate_rejects_the_legal_original_and_accepts_the_sanitised_copy() {
        use fmi::fmi2::schema::Fmi2ModelDescription;
        use std::str::FromStr;
        assert!(
            Fmi2ModelDescription::from_str(LEGAL).is_err(),
            "the fmi crate was expected to reject canHandleMultipleSetPerTimeInstant"
        );
        let clean = sanitise(LEGAL).unwrap();
        assert!(!clean.contains("canHandleMultipleSetPerTimeInstant"));
        assert!(!clean.contains("Annotations"));
        let md = Fmi2ModelDescription::from_str(&clean).unwrap();
        assert_eq!(md.guid, "{g}");
        assert_eq!(md.model_variables.variables.len(), 4);
        let cs = md.co_simulation.unwrap();
        assert_eq!(cs.can_handle_variable_communication_step_size, Some(true));
    }

    #[test]
    fn reader_keeps_units_ranges_and_types() {
        let d = read(LEGAL).unwrap();
        assert_eq!(d.model.model_name, "M");
        assert_eq!(d.generation_tool.as_deref(), Some("T"));
        assert!(d.has_model_exchange);
        assert!(d.model.co_simulation.can_handle_variable_communication_step_size);
        assert!(!d.model.co_simulation.can_serialize_fmu_state);
        assert_eq!(d.model.units[0].m, 1);
        let x = &d.model.variables[0];
        assert_eq!(x.causality, Causality::Output);
        assert_eq!(x.variability, Variability::Continuous);
        assert_eq!(
            x.ty,
            VariableType::Real {
                start: None,
                unit: Some("m".into()),
                min: Some(-1.0),
                max: Some(1.0)
            }
        );
        assert_eq!(d.model.variables[2].ty, VariableType::Boolean { start: Some(true) });
        assert_eq!(d.enumerations, vec![4]);
        assert_eq!(
            d.model.default_experiment.unwrap().step_size,
            Some(0.01),
            "DefaultExperiment"
        );
    }

    #[test]
    fn broken_descriptions_name_the_problem() {
        let e = read("<fmiModelDescription fmiVersion=\"2.0\">\n<a></b></fmiModelDescription>").unwrap_err();
        assert!(e.contains("not well-formed XML") && e.contains("2:"), "{e}");
        let e = read("<fmiModelDescription fmiVersion=\"2.0\"").unwrap_err();
        assert!(e.contains("not well-formed XML"), "{e}");
        let e = read("<other/>").unwrap_err();
        assert!(e.contains("<other>"), "{e}");
        let e = read(r#"<fmiModelDescription fmiVersion="3.0" modelName="m" guid="g"/>"#).unwrap_err();
        assert!(e.contains("only FMI 2.0"), "{e}");
        let e = read(
            r#"<fmiModelDescription fmiVersion="2.0" modelName="m" guid="g"><ModelVariables/></fmiModelDescription>"#,
        )
        .unwrap_err();
        assert_eq!(e, NO_COSIM);
        let bad = LEGAL.replace("valueReference=\"2\"", "valueReference=\"two\"");
        let e = read(&bad).unwrap_err();
        assert!(
            e.contains("ScalarVariable 2 (`n`)") && e.contains("valueReference"),
            "{e}"
        );
    }
}
