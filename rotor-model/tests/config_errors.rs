//! Every invalid setting is rejected before anything runs, with an error that
//! names the field, the value and what is allowed; nothing panics.

use rotor_model::{ModelError, Rotor, RotorConfig, SpeedProfile, TruthIntegrator, TruthSettings, presets};

/// A setting's name, an edit that breaks it, and the value the error names.
type Case = (&'static str, fn(&mut RotorConfig), &'static str);
type NanCase = (&'static str, fn(&mut RotorConfig));

fn expect_bad(cfg: RotorConfig, field: &str, value: &str) {
    match Rotor::new(cfg) {
        Err(ModelError::BadParameter {
            field: f,
            value: v,
            allowed,
        }) => {
            assert_eq!(f, field);
            assert_eq!(v, value, "{field}");
            assert!(!allowed.is_empty());
            let msg = ModelError::BadParameter {
                field: f,
                value: v,
                allowed,
            }
            .to_string();
            assert!(msg.contains(field) && msg.contains(value), "{msg}");
        }
        other => panic!("{field}: expected BadParameter, got {other:?}"),
    }
}

#[test]
fn non_positive_geometry_and_material() {
    let cases: [Case; 6] = [
        ("elements[0].length", |c| c.elements[0].length = 0.0, "0"),
        ("elements[3].area", |c| c.elements[3].area = -1.0, "-1"),
        ("elements[7].second_moment", |c| c.elements[7].second_moment = 0.0, "0"),
        ("elements[2].density", |c| c.elements[2].density = -7850.0, "-7850"),
        (
            "elements[1].youngs_modulus",
            |c| c.elements[1].youngs_modulus = 0.0,
            "0",
        ),
        ("contacts[0].clearance", |c| c.contacts[0].clearance = 0.0, "0"),
    ];
    for (field, edit, value) in cases {
        let mut cfg = presets::paper();
        edit(&mut cfg);
        expect_bad(cfg, field, value);
    }
}

#[test]
fn negative_stiffness_damping_friction() {
    let cases: [Case; 6] = [
        ("bearings[0].stiffness", |c| c.bearings[0].stiffness = -1.0, "-1"),
        ("bearings[1].damping", |c| c.bearings[1].damping = -5.0, "-5"),
        ("rayleigh.alpha", |c| c.rayleigh.alpha = -0.1, "-0.1"),
        ("contacts[0].friction", |c| c.contacts[0].friction = -0.2, "-0.2"),
        (
            "contacts[0].stiffness_factor",
            |c| c.contacts[0].stiffness_factor = -1.0,
            "-1",
        ),
        ("unbalance[0].mass", |c| c.unbalance[0].mass = -20.0, "-20"),
    ];
    for (field, edit, value) in cases {
        let mut cfg = presets::paper();
        edit(&mut cfg);
        expect_bad(cfg, field, value);
    }
}

#[test]
fn node_out_of_range() {
    let cases: [Case; 4] = [
        ("bearings[1].node", |c| c.bearings[1].node = 10, "10"),
        ("contacts[0].node", |c| c.contacts[0].node = 0, "0"),
        ("unbalance[0].node", |c| c.unbalance[0].node = 42, "42"),
        (
            "external_force.node",
            |c| c.external_force = Some(rotor_model::ExternalForce { node: 11 }),
            "11",
        ),
    ];
    for (field, edit, value) in cases {
        let mut cfg = presets::paper();
        edit(&mut cfg);
        expect_bad(cfg, field, value);
    }
}

#[test]
fn nan_anywhere() {
    let cases: [NanCase; 6] = [
        ("elements[4].length", |c| c.elements[4].length = f64::NAN),
        ("bearings[0].stiffness", |c| c.bearings[0].stiffness = f64::NAN),
        ("rayleigh.beta", |c| c.rayleigh.beta = f64::NAN),
        ("unbalance[0].phase", |c| c.unbalance[0].phase = f64::NAN),
        ("contacts[0].rotor_radius", |c| c.contacts[0].rotor_radius = f64::NAN),
        ("speed.omega_final", |c| {
            c.speed = SpeedProfile::RunUp {
                omega_final: f64::NAN,
                tau: 0.5,
            }
        }),
    ];
    for (field, edit) in cases {
        let mut cfg = presets::paper();
        edit(&mut cfg);
        expect_bad(cfg, field, "NaN");
    }
    // and infinity
    let mut cfg = presets::paper();
    cfg.contacts[0].friction = f64::INFINITY;
    expect_bad(cfg, "contacts[0].friction", "inf");
}

#[test]
fn speed_table_must_increase() {
    let mut cfg = presets::paper();
    cfg.speed = SpeedProfile::Table {
        time: vec![0.0, 1.0, 1.0, 2.0],
        omega: vec![0.0, 1.0, 2.0, 3.0],
    };
    expect_bad(cfg.clone(), "speed.time[2]", "1");
    cfg.speed = SpeedProfile::Table {
        time: vec![0.0, 2.0, 1.0],
        omega: vec![0.0, 1.0, 2.0],
    };
    expect_bad(cfg.clone(), "speed.time[2]", "1");
    cfg.speed = SpeedProfile::Table {
        time: vec![0.0, 1.0],
        omega: vec![0.0],
    };
    expect_bad(cfg, "speed.omega", "1 entries");
}

#[test]
fn truth_settings_are_checked() {
    let rotor = Rotor::new(presets::paper()).unwrap();
    for step in [0.0, -1e-5, f64::NAN] {
        let err = TruthIntegrator::new(
            &rotor,
            TruthSettings {
                step,
                ..Default::default()
            },
        )
        .unwrap_err();
        assert!(
            matches!(err, ModelError::BadParameter { ref field, .. } if field == "step"),
            "{err}"
        );
    }
}

#[test]
fn toml_partial_files_fill_in_defaults_and_unknown_keys_are_errors() {
    // a partial file: only the friction of the contact changes... arrays are
    // replaced whole, so give the whole contact
    let text = r#"
        [rayleigh]
        alpha = 0.001

        [speed]
        kind = "constant"
        omega = 100.0
    "#;
    let cfg = RotorConfig::from_toml_str(text).unwrap();
    assert_eq!(cfg.rayleigh.alpha, 0.001);
    assert_eq!(cfg.rayleigh.beta, 0.002);
    assert_eq!(cfg.elements, presets::paper().elements);
    assert_eq!(cfg.speed, SpeedProfile::Constant { omega: 100.0 });

    for (text, needle) in [
        ("[rayleigh]\nalfa = 0.1\n", "alfa"),
        ("typo = 1\n", "typo"),
        (
            "[speed]\nkind = \"run-up\"\nomega_final = 1.0\ntau = 1.0\nextra = 2\n",
            "extra",
        ),
        (
            "[[contacts]]\nnode = 5\nclearance = 1e-3\nstiffness_factor = 1\nfriction = 0.2\nrotor_radius = 0.2\nmu = 1\n",
            "mu",
        ),
    ] {
        let err = RotorConfig::from_toml_str(text).unwrap_err();
        assert!(
            matches!(err, ModelError::Toml(ref m) if m.contains(needle)),
            "{needle}: {err}"
        );
    }
    // values are validated after parsing
    let err = RotorConfig::from_toml_str("[rayleigh]\nalpha = -1.0\n").unwrap_err();
    assert!(matches!(err, ModelError::BadParameter { ref field, .. } if field == "rayleigh.alpha"));
    // round trip
    let cfg = presets::paper();
    assert_eq!(RotorConfig::from_toml_str(&cfg.to_toml_string()).unwrap(), cfg);
}
