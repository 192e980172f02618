//! `laptrace metrics`: the binary on small trajectory CSVs in the layout `laptrace process
//! --instrument` writes.

use std::process::Command;

/// A CSV of `laptrace process --instrument`'s layout: rest, a 6 cm minimum-jerk reach
/// along x in 1 s, rest; 200 Hz; optionally a second device 5 cm to the right doing the same
/// reach along y.
fn csv(two_devices: bool) -> String {
    let mut s = String::from(
        "time_s,quat_w,quat_x,quat_y,quat_z,pos_x_m,pos_y_m,pos_z_m,tip_x_m,tip_y_m,tip_z_m,depth_m",
    );
    s.push_str(if two_devices { ",device\n" } else { "\n" });
    for k in 0..=600 {
        let t = k as f64 / 200.0;
        let tau = (t - 1.0).clamp(0.0, 1.0);
        let mj = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau));
        let devices: &[(f64, f64, &str)] = if two_devices {
            &[(0.06 * mj, 0.0, "0"), (0.05, 0.06 * mj, "1")]
        } else {
            &[(0.06 * mj, 0.0, "")]
        };
        for &(x, y, id) in devices {
            let tip = [x - 0.03, 0.08 + y, -0.14];
            let depth = (tip[0] * tip[0] + tip[1] * tip[1] + tip[2] * tip[2]).sqrt();
            s.push_str(&format!(
                "{t},1,0,0,0,0,0,0.26,{},{},{},{depth}",
                tip[0], tip[1], tip[2]
            ));
            if two_devices {
                s.push_str(&format!(",{id}"));
            }
            s.push('\n');
        }
    }
    s
}

fn run(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_laptrace"))
        .arg("metrics")
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn one_and_two_instruments_and_a_bad_cell() {
    let dir = std::env::temp_dir().join(format!("laptrace-metrics-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let one = dir.join("one.csv");
    std::fs::write(&one, csv(false)).unwrap();
    let (ok, out, err) = run(&[one.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let path = v["path_length_m"].as_f64().unwrap();
    assert!((path - 0.06).abs() < 1e-3, "{out}");
    assert_eq!(v["movements"].as_f64(), Some(1.0), "{out}");
    // LDLJ of a minimum-jerk reach, −ln(720/1.875²) = −5.32, within the 5 Hz filter's effect.
    assert!((v["ldlj"].as_f64().unwrap() + 5.32).abs() < 0.3, "{out}");

    let (ok, out, err) = run(&[one.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(
        out.lines().any(|l| l.starts_with("path_length_m 0.0")),
        "{out}"
    );

    let two = dir.join("two.csv");
    std::fs::write(&two, csv(true)).unwrap();
    let (ok, out, err) = run(&[two.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(
        (v["right"]["path_length_m"].as_f64().unwrap() - 0.06).abs() < 1e-3,
        "{out}"
    );
    assert!(
        (v["pair"]["handedness_ratio"].as_f64().unwrap() - 1.0).abs() < 1e-3,
        "{out}"
    );
    assert!(
        v["pair"]["speed_correlation"].as_f64().unwrap() > 0.99,
        "{out}"
    );

    let bad = dir.join("bad.csv");
    let mut text = csv(false);
    text = text.replacen("\n0.5,", "\n0.5x,", 1);
    std::fs::write(&bad, text).unwrap();
    let (ok, _, err) = run(&[bad.to_str().unwrap()]);
    assert!(!ok);
    let at = format!("{}:102:1:", bad.display());
    assert!(err.contains(&at), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
