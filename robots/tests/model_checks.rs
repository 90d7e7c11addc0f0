//! Model checks at load time: inertias must be symmetric positive semi-definite (an error naming
//! the link); the triangle inequality and zero effort or velocity limits are warnings.

use nalgebra::Matrix3;
use robots::model::{check_rotational_inertia, check_triangle_inequality};
use robots::{load_robot, Model, ModelOptions, RobotRequest};

/// A two-link arm whose `arm` link has the given inertia and whose joint has the given limits.
fn urdf(inertia: &str, effort: &str, velocity: &str) -> String {
    format!(
        r#"<robot name="arm">
  <link name="base"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <link name="arm"><inertial><mass value="1"/><inertia {inertia}/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="{effort}" velocity="{velocity}"/></joint>
</robot>"#
    )
}

const GOOD: &str = r#"ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1""#;

fn load(text: &str) -> Result<Model, String> {
    Model::from_urdf_str(text, "arm.urdf", &ModelOptions::default()).map_err(|e| e.to_string())
}

#[test]
fn unphysical_inertias_are_rejected_naming_the_link() {
    let cases = [
        // The finding of issue 14: a negative diagonal entry loaded without a word.
        (
            r#"ixx="-5" ixy="0" ixz="0" iyy="1" iyz="0" izz="1""#,
            "positive semi-definite",
        ),
        // Positive diagonal, but not PSD (|ixy| > sqrt(ixx iyy)).
        (
            r#"ixx="1" ixy="2" ixz="0" iyy="1" iyz="0" izz="1""#,
            "positive semi-definite",
        ),
    ];
    for (inertia, expected) in cases {
        let e = load(&urdf(inertia, "10", "5")).unwrap_err();
        assert!(
            e.contains("arm.urdf") && e.contains("link 'arm'") && e.contains(expected),
            "{inertia}: {e}"
        );
        assert!(!e.contains('\n'), "{e}");
    }
    // PSD, but I1 + I2 < I3: no rigid body has it, yet many published URDFs do; it loads,
    // with a warning naming the link.
    let m = load(&urdf(
        r#"ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="1""#,
        "10",
        "5",
    ))
    .unwrap();
    let w = m.warnings();
    assert!(
        w.len() == 1 && w[0].contains("link 'arm'") && w[0].contains("triangle inequality"),
        "{w:?}"
    );
    // The boundary cases are accepted: a thin rod (I1 = 0, I2 = I3) and a point mass.
    for inertia in [
        r#"ixx="0" ixy="0" ixz="0" iyy="0.5" iyz="0" izz="0.5""#,
        r#"ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0""#,
        GOOD,
    ] {
        load(&urdf(inertia, "10", "5")).unwrap_or_else(|e| panic!("{inertia}: {e}"));
    }
}

#[test]
fn the_inertia_check_agrees_with_an_independent_criterion() {
    // Sylvester's criterion (all principal minors >= 0) for PSD, on a grid of symmetric
    // matrices; the eigenvalue-based check must agree away from the boundary.
    let mut disagreements = 0;
    for a in [-1.0f64, 0.5, 1.0, 2.0] {
        for b in [-1.5f64, 0.0, 0.3, 1.2] {
            for c in [0.2, 1.0, 3.0] {
                let m = Matrix3::new(a, b, 0.0, b, 1.0, 0.0, 0.0, 0.0, c);
                let minors = [a, 1.0, c, a - b * b, a * c, c, m.determinant()];
                let psd = minors.iter().all(|&x| x >= -1e-12);
                // Diagonal principal moments (the matrix is block diagonal: eigenvalues of the
                // 2x2 block and c) for the triangle inequality.
                let t = 0.5 * (a + 1.0);
                let d = (0.25 * (a - 1.0) * (a - 1.0) + b * b).sqrt();
                let mut ev = [t - d, t + d, c];
                ev.sort_by(f64::total_cmp);
                if ev[0].abs() > 1e-6 && psd != check_rotational_inertia(&m).is_ok() {
                    disagreements += 1;
                }
                let triangle = ev[0] + ev[1] >= ev[2];
                let margin = (ev[0] + ev[1] - ev[2]).abs();
                if margin > 1e-6 && triangle != check_triangle_inequality(&m).is_ok() {
                    disagreements += 1;
                }
            }
        }
    }
    assert_eq!(disagreements, 0);
}

#[test]
fn zero_effort_or_velocity_limits_are_warnings_and_catalogue_robots_load_clean() {
    let m = load(&urdf(GOOD, "0", "0")).unwrap();
    let w = m.warnings();
    assert_eq!(w.len(), 2, "{w:?}");
    assert!(w[0].contains("joint 'shoulder'") && w[0].contains("zero effort limit"));
    assert!(w[1].contains("zero velocity limit"));
    assert!(load(&urdf(GOOD, "10", "5")).unwrap().warnings().is_empty());
    // The catalogue's robots pass the inertia checks; Draco's virtual joints (effort 0) are
    // unactuated and not reported.
    for name in ["draco_one_leg", "valkyrie"] {
        let m = load_robot(&RobotRequest::named(name)).unwrap();
        assert!(m.warnings().is_empty(), "{name}: {:?}", m.warnings());
    }
}
