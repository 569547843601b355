//! Exploratory: which reading of Table 1 gives the paper's whirls?
use rotor_model::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let steps: Vec<f64> = if args.len() > 1 {
        vec![args[1].parse().unwrap()]
    } else {
        vec![1e-5]
    };
    for e in [Table1Reading::Steel, Table1Reading::AsPrinted] {
        for kb in [1e9, 1e8, 1e10] {
            for init in [InitialCondition::Rest, InitialCondition::StaticSag] {
                for slip in [SlipVelocity::Geometric, SlipVelocity::Literal] {
                    for &h in &steps {
                        let mut line = format!("{e:?} kb={kb:.0e} {init:?} {slip:?} h={h:.0e}:");
                        for mu in [0.2, 0.5] {
                            let mut cfg = presets::paper_with(e);
                            for b in &mut cfg.bearings {
                                b.stiffness = kb;
                            }
                            cfg.contacts[0].friction = mu;
                            cfg.contacts[0].slip_velocity = slip;
                            let rotor = Rotor::new(cfg).unwrap();
                            let mut sim = TruthIntegrator::new(
                                &rotor,
                                TruthSettings {
                                    step: h,
                                    initial: init.clone(),
                                    ..Default::default()
                                },
                            )
                            .unwrap();
                            sim.advance_to(4.0);
                            let w0 = sim.whirl_angle();
                            let c0 = sim.contact_steps()[0];
                            let mut fmax: f64 = 0.0;
                            for i in 1..=1000 {
                                sim.advance_to(4.0 + i as f64 * 1e-3);
                                let f = sim.contact_forces()[0];
                                fmax = fmax.max(f.fy.hypot(f.fx));
                            }
                            let rate = sim.whirl_angle() - w0;
                            let frac = (sim.contact_steps()[0] - c0) as f64 / 1e5 * (1e-5 / h);
                            line += &format!(
                                "  mu={mu}: first={:.3} rate={rate:.0} frac={frac:.2} Fmax={:.0}kN",
                                sim.first_contact_time().unwrap_or(f64::NAN),
                                fmax / 1e3
                            );
                        }
                        println!("{line}");
                    }
                }
            }
        }
    }
}
