//! `estop-gateway --check-config`: a summary of what a configuration makes the gateway do, for
//! the person installing it, and the warnings about settings that parse but should not ship.
//!
//! Warnings (`--strict` makes them an error, exit 1): the reset token still the shipped default
//! (anyone who read the README could end a stop), and a `trigger.gpio_path` the gateway cannot
//! read or that does not read 0 or 1 (the hook treats such an input as pressed: the gateway
//! would stop the car as soon as it starts).

use std::fmt::Write as _;
use std::path::Path;

use estop_supervisor::config::Config;
use estop_supervisor::settings::{Settings, SettingsError};

use crate::journal;
use crate::shell::gpio_active;

/// The human summary of a valid configuration read from `path`.
pub fn summary(path: &Path, config: &Config) -> Result<String, SettingsError> {
    let s = config.settings()?;
    let ms = |d: std::time::Duration| format!("{:.0} ms", d.as_secs_f64() * 1e3);
    let yes = |b: bool| if b { "yes" } else { "no" };
    let mut out = String::new();
    let _ = writeln!(out, "{}: ok", path.display());
    let b = &config.buses;
    let restart = if b.restart_after_s > 0.0 {
        format!("bus-off restart after {} s", b.restart_after_s)
    } else {
        "no bus-off restart".to_owned()
    };
    let _ = writeln!(
        out,
        "buses      autonomy {}, vehicle {} ({restart})",
        b.autonomy, b.vehicle
    );
    let enable = if s.arm_requires_enable {
        " with EN set"
    } else {
        ""
    };
    let gpio = if config.trigger.gpio_path.is_empty() {
        "GPIO off".to_owned()
    } else {
        format!(
            "GPIO {} (active {}, polled every {:.0} ms)",
            config.trigger.gpio_path,
            if config.trigger.gpio_active_low {
                "low"
            } else {
                "high"
            },
            config.trigger.gpio_poll_s * 1e3
        )
    };
    let _ = writeln!(
        out,
        "triggers   EstopTrigger (either bus); silence of BrakeCmd, ThrottleCmd or SteeringCmd \
         for {} once armed (armed by all three{enable}); SIGUSR1; {gpio}",
        ms(s.command_timeout)
    );
    let _ = writeln!(
        out,
        "timing     control every {}, own commands every {}, EstopStatus every {}; \
         measurements stale after {}, SafePath after {}",
        ms(s.control_period),
        ms(s.command_period),
        ms(s.status_period),
        ms(s.measurement_max_age),
        ms(s.path_max_age)
    );
    let _ = writeln!(
        out,
        "stop       profile {}, {}, path tracking {}, replanning {}; brake at most {} N·m, \
         hold {} N·m, Park at standstill {}",
        s.plan_options.profile.name(),
        match s.plan_options.mu_nominal {
            Some(nominal) => format!(
                "mu in [{}, {nominal}] (judged at mu_min {})",
                s.plan_options.mu, s.plan_options.mu
            ),
            None => format!("mu {}", s.plan_options.mu),
        },
        if s.control.path_tracking {
            "on"
        } else {
            "off (straight fallback only)"
        },
        if s.replan.enabled { "on" } else { "off" },
        s.max_brake_torque,
        s.hold_brake_torque,
        yes(s.park_when_stopped)
    );
    let _ = writeln!(out, "control    {}", control(&s));
    let _ = writeln!(out, "vehicle    {}", vehicle(&s));
    let _ = writeln!(
        out,
        "fallback   {} m/s² (at most {} m/s²), jerk {} m/s³",
        config.fallback.deceleration, config.fallback.max_deceleration, config.fallback.jerk
    );
    let token_note = if config.reset.token == Settings::default().reset_token {
        " (the shipped default)"
    } else {
        ""
    };
    let _ = writeln!(
        out,
        "reset      token {:#010X}{token_note}; from autonomy {}, from vehicle {}",
        config.reset.token,
        yes(config.reset.from_autonomy),
        yes(config.reset.from_vehicle)
    );
    let candump = if config.log.candump.is_empty() {
        "candump log off".to_owned()
    } else {
        format!(
            "candump log {} (replay journal {})",
            config.log.candump,
            journal::path_for(Path::new(&config.log.candump)).display()
        )
    };
    let _ = writeln!(
        out,
        "logs       level {}, stderr (journald); {candump}; stop marker {}",
        config.log.level,
        if config.stop.resume_file.is_empty() {
            "off"
        } else {
            &config.stop.resume_file
        }
    );
    if !config.active.forward_ids.is_empty() {
        let ids: Vec<String> = config
            .active
            .forward_ids
            .iter()
            .map(|id| format!("{id:#05X}"))
            .collect();
        let _ = writeln!(out, "active     still forwarded: {}", ids.join(", "));
    }
    Ok(out)
}

/// The tracking law and its weights (`[control]`): what steers and brakes the stop.
fn control(s: &Settings) -> String {
    let c = &s.control;
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let q: Vec<f64> = c.weights.q.diagonal().iter().copied().collect();
    let lqr = format!("LQR Q diag({}), R {}", list(&q), c.weights.r);
    let law = match c.law.name() {
        "lqr" => format!("lqr (LQR steering with feed-forward, eq. 12 braking), {lqr}"),
        "lag_lqr" => format!(
            "lag_lqr (the LQR on a model with the steering actuator's lag, estop-core's \
             weights), gain schedule {lqr}"
        ),
        "mpc" => format!(
            "mpc (steering and braking in one program inside the friction circles, \
             estop-core's tuning), its fallback's {lqr}"
        ),
        other => format!("{other}, {lqr}"),
    };
    format!(
        "law {law}; steering held below {} m/s",
        c.steering_hold_speed
    )
}

/// The vehicle the stop is planned and tracked for: the MKZ of Table 3 with the `[vehicle]`
/// overrides (each with the MKZ's value), and the deceleration its brakes give.
fn vehicle(s: &Settings) -> String {
    let mkz = Settings::default().vehicle.parameters();
    let overrides: Vec<String> = s
        .vehicle
        .parameters()
        .iter()
        .zip(mkz)
        .filter(|((_, x), (_, d))| x.to_bits() != d.to_bits())
        .map(|((k, x), (_, d))| format!("{k} = {x} (MKZ {d})"))
        .collect();
    let base = if overrides.is_empty() {
        "MKZ (Table 3), no overrides".to_owned()
    } else {
        format!("MKZ (Table 3) with {}", overrides.join(", "))
    };
    format!(
        "{base}; brake efficiency {}, brakes give at most {:.2} m/s²",
        s.vehicle.brake_efficiency,
        s.vehicle.max_deceleration()
    )
}

/// What a valid configuration should not ship with (see the module documentation).
pub fn warnings(config: &Config) -> Vec<String> {
    let mut out = Vec::new();
    if config.reset.token == Settings::default().reset_token {
        out.push(format!(
            "reset.token is the shipped default {:#010X}: anyone who has read the README can \
             reset a stop; set your own",
            config.reset.token
        ));
    }
    let gpio = &config.trigger.gpio_path;
    if !gpio.is_empty() {
        match std::fs::read_to_string(gpio) {
            Err(e) => out.push(format!(
                "trigger.gpio_path {gpio}: the gateway cannot read it ({e}); an unreadable \
                 input counts as pressed, so the gateway would stop at once (export the pin, \
                 give the service the `gpio` group)"
            )),
            Ok(text) if gpio_active(&text, config.trigger.gpio_active_low).is_none() => {
                out.push(format!(
                    "trigger.gpio_path {gpio}: reads {:?}, not 0 or 1 (not a GPIO value file?); \
                     it counts as pressed",
                    text.trim()
                ));
            }
            Ok(_) => {}
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shows_every_setting_that_changes_the_stop() {
        let mut c = Config::default();
        c.planning.profile = "friction-aware".to_owned();
        c.planning.mu = 0.8;
        c.control.law = "mpc".to_owned();
        c.control.lqr_q = [1.0, 0.0, 2.0, 0.5];
        c.control.lqr_r = 3.0;
        c.vehicle.brake_efficiency = Some(0.9);
        c.vehicle.m = Some(1950.0);
        let text = summary(Path::new("x.toml"), &c).unwrap();
        assert!(text.contains("profile friction_aware, mu 0.8,"), "{text}");
        assert!(text.contains("control    law mpc ("), "{text}");
        assert!(text.contains("Q diag(1, 0, 2, 0.5), R 3;"), "{text}");
        assert!(
            text.contains(
                "MKZ (Table 3) with m = 1950 (MKZ 1857), brake_efficiency = 0.9 (MKZ 0.85);"
            ),
            "{text}"
        );
        assert!(
            text.contains("brake efficiency 0.9, brakes give at most"),
            "{text}"
        );
        c.control.law = "lag_lqr".to_owned();
        let text = summary(Path::new("x.toml"), &c).unwrap();
        assert!(text.contains("control    law lag_lqr ("), "{text}");
    }

    #[test]
    fn summarises_and_warns() {
        let c = Config::default();
        let text = summary(Path::new("x.toml"), &c).unwrap();
        assert!(text.starts_with("x.toml: ok\n"), "{text}");
        assert!(text.contains("autonomy can0, vehicle can1"), "{text}");
        assert!(text.contains("for 50 ms once armed"), "{text}");
        assert!(text.contains("(the shipped default)"), "{text}");
        assert!(text.contains("candump log off"), "{text}");
        assert!(
            text.contains("stop       profile friction_aware, mu 1,"),
            "{text}"
        );
        assert!(
            text.contains("control    law mpc (") && text.contains("Q diag(0.3, 0, 1, 0.5), R 1"),
            "{text}"
        );
        assert!(
            text.contains("vehicle    MKZ (Table 3), no overrides"),
            "{text}"
        );
        let w = warnings(&c);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(w[0].starts_with("reset.token is the shipped default"));

        let dir = std::env::temp_dir().join(format!("estop-check-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let value = dir.join("value");
        std::fs::write(&value, "1\n").unwrap();
        let mut c = Config::default();
        c.reset.token = 0x1234_5678;
        c.trigger.gpio_path = value.display().to_string();
        assert!(warnings(&c).is_empty());
        std::fs::write(&value, "high\n").unwrap();
        assert!(warnings(&c)[0].contains("not 0 or 1"));
        c.trigger.gpio_path = dir.join("missing").display().to_string();
        assert!(warnings(&c)[0].contains("cannot read it"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
