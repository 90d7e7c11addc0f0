//! The yardstick's columns (issue 26, `algorithms::trajopt::yardstick`), shared by Table 1 and
//! the peer table so that every plan is printed on one scale: the single NLP's objective of
//! eqs. 34-35 toward the final goal over the whole trajectory, the effort `sum |u|^2 dt`, the
//! duration, the output path length, and the margins (smallest CoP distance to a sole edge,
//! largest friction ratio, smallest joint-limit distance).

use crate::numbers::stats;

/// The counters' suffixes, in column order.
const FIGURES: [(&str, &str, usize); 7] = [
    ("yardstick_objective", "eq. 34 to goal", 4),
    ("yardstick_effort", "effort (N m)^2 s", 2),
    ("yardstick_duration", "duration s", 2),
    ("yardstick_path_length", "path m", 4),
    ("yardstick_cop_edge_min", "CoP edge m", 4),
    ("yardstick_friction_ratio_max", "friction ratio", 3),
    ("yardstick_joint_limit_distance_min", "joint-limit dist.", 4),
];

/// `| a | b | ...` header cells (no leading or trailing bar) and their `---` separators.
pub fn header() -> (String, String) {
    let names: Vec<&str> = FIGURES.iter().map(|f| f.1).collect();
    (names.join(" | "), vec!["---"; FIGURES.len()].join("|"))
}

/// The cells of one row: `values(suffix)` gives the figure over the row's runs, printed as
/// `median [min, max]` (or `-`).
pub fn cells(values: &dyn Fn(&str) -> Vec<f64>) -> String {
    FIGURES
        .iter()
        .map(|&(suffix, _, digits)| {
            let mut v: Vec<f64> = values(suffix)
                .into_iter()
                .filter(|x| x.is_finite())
                .collect();
            match stats(&mut v) {
                None => "-".into(),
                Some((median, lo, hi)) if lo == hi => format!("{median:.digits$}"),
                Some((median, lo, hi)) => {
                    format!("{median:.digits$} [{lo:.digits$}, {hi:.digits$}]")
                }
            }
        })
        .collect::<Vec<_>>()
        .join(" | ")
}
