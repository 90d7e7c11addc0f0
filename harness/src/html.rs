//! `ctbench report --format html`: one self-contained HTML page (issue 16), to open from disk.
//!
//! Nothing is fetched when the page is viewed: no script, no style sheet or font from
//! elsewhere; the plots are inline SVG written here and the figures are the run directories'
//! PNG files as `data:` URIs. The page holds:
//!
//! 1. **Runs**: the tables of `ctbench report` (the summary over seeds, Table 1 beside the
//!    paper's, the peer table, the provenance ledger), produced by [`crate::report::render`]
//!    and converted from its Markdown by [`markdown_to_html`] (so the two formats cannot
//!    disagree);
//! 2. **Figures**: every `*.png` of every run directory given;
//! 3. **History** ([`crate::history`]): per benchmark (`experiment/run/stage/metric` and kind)
//!    its value over the revisions, ordered by commit date (one x position per revision of the
//!    whole history, so that the plots line up; one line per machine), with the noise band
//!    `value * (1 +- noise)`, the baseline (dashed) and the regression threshold
//!    `baseline * threshold` (dotted; when it lies more than 1.5 times the values' span above
//!    them, a note instead, so that the values are not squashed) as recorded at each revision,
//!    and a red marker at each
//!    revision where `bench` flagged it, linked to that revision: `URL/commit/<rev>` with
//!    `--repo-url URL`, else the page's list of revisions. Counters (deterministic) are folded
//!    per experiment under the timings;
//! 4. **Revisions**: the list of revisions with their date, machines, toolchains and number of
//!    flagged benchmarks.
//!
//! All text is escaped ([`escape`]); element ids are derived from indices, never from names.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use base64::Engine;

use crate::history::{self, Kind, Row};
use crate::numbers::num;
use crate::records::RunRecord;

pub struct HtmlOptions {
    /// Output directories of `run` (may be empty when a history is given).
    pub dirs: Vec<PathBuf>,
    pub history: Option<PathBuf>,
    pub repo_url: Option<String>,
}

/// `&`, `<`, `>`, `"` and `'` as entities: safe in text and in quoted attributes.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// Inline Markdown of the report's cells: escaped, then `**bold**` and `` `code` ``.
fn inline(s: &str) -> String {
    let text = escape(s);
    let mut out = String::new();
    let mut rest = text.as_str();
    while !rest.is_empty() {
        if let Some(r) = rest.strip_prefix("**") {
            if let Some(end) = r.find("**") {
                let _ = write!(out, "<strong>{}</strong>", &r[..end]);
                rest = &r[end + 2..];
                continue;
            }
        }
        if let Some(r) = rest.strip_prefix('`') {
            if let Some(end) = r.find('`') {
                let _ = write!(out, "<code>{}</code>", &r[..end]);
                rest = &r[end + 1..];
                continue;
            }
        }
        let c = rest.chars().next().unwrap_or(' ');
        out.push(c);
        rest = &rest[c.len_utf8()..];
    }
    out
}

/// The cells of a Markdown table row; `\|` is a literal bar.
fn cells(line: &str) -> Vec<String> {
    let inner = line.trim().trim_start_matches('|');
    let inner = inner.strip_suffix('|').unwrap_or(inner);
    let mut cells = vec![String::new()];
    let mut chars = inner.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '\\' if chars.peek() == Some(&'|') => {
                chars.next();
                cells.last_mut().unwrap().push('|');
            }
            '|' => cells.push(String::new()),
            c => cells.last_mut().unwrap().push(c),
        }
    }
    cells.iter().map(|c| c.trim().to_string()).collect()
}

/// The Markdown subset that `ctbench report` writes (headings, pipe tables, paragraphs,
/// `**bold**`, `` `code` ``) as HTML; headings move one level down (`##` becomes `h3`).
pub fn markdown_to_html(md: &str) -> String {
    let mut out = String::new();
    let mut paragraph: Vec<&str> = Vec::new();
    let mut table: Vec<&str> = Vec::new();
    let flush_paragraph = |p: &mut Vec<&str>, out: &mut String| {
        if !p.is_empty() {
            let _ = writeln!(out, "<p>{}</p>", inline(&p.join(" ")));
            p.clear();
        }
    };
    let flush_table = |t: &mut Vec<&str>, out: &mut String| {
        if t.is_empty() {
            return;
        }
        out.push_str("<table>\n");
        for (i, line) in t.iter().enumerate() {
            let row = cells(line);
            if row
                .iter()
                .all(|c| !c.is_empty() && c.chars().all(|ch| ch == '-' || ch == ':'))
            {
                continue;
            }
            let tag = if i == 0 { "th" } else { "td" };
            out.push_str("<tr>");
            for c in row {
                let _ = write!(out, "<{tag}>{}</{tag}>", inline(&c));
            }
            out.push_str("</tr>\n");
        }
        out.push_str("</table>\n");
        t.clear();
    };
    for line in md.lines() {
        let trimmed = line.trim();
        if trimmed.starts_with('|') {
            flush_paragraph(&mut paragraph, &mut out);
            table.push(trimmed);
            continue;
        }
        flush_table(&mut table, &mut out);
        let level = trimmed.chars().take_while(|&c| c == '#').count();
        if level > 0 && trimmed[level..].starts_with(' ') {
            flush_paragraph(&mut paragraph, &mut out);
            let h = (level + 1).min(6);
            let _ = writeln!(out, "<h{h}>{}</h{h}>", inline(trimmed[level..].trim()));
        } else if trimmed.is_empty() {
            flush_paragraph(&mut paragraph, &mut out);
        } else {
            paragraph.push(trimmed);
        }
    }
    flush_paragraph(&mut paragraph, &mut out);
    flush_table(&mut table, &mut out);
    out
}

/// A revision as it may appear in an element id.
fn rev_anchor(rev: &str) -> String {
    let safe: String = rev
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("rev-{safe}")
}

/// A revision in a URL path: everything but `[A-Za-z0-9._-]` percent-encoded.
fn percent(rev: &str) -> String {
    rev.bytes()
        .map(|b| {
            if b.is_ascii_alphanumeric() || b"-._".contains(&b) {
                (b as char).to_string()
            } else {
                format!("%{b:02X}")
            }
        })
        .collect()
}

fn rev_href(rev: &str, repo_url: Option<&str>) -> String {
    match repo_url {
        Some(url) => format!("{}/commit/{}", url.trim_end_matches('/'), percent(rev)),
        None => format!("#{}", rev_anchor(rev)),
    }
}

const STYLE: &str = "
body{font-family:sans-serif;margin:1.5em;color:#222;max-width:1200px}
table{border-collapse:collapse;margin:.5em 0 1em;font-size:13px}
td,th{border:1px solid #ccc;padding:2px 6px;text-align:left;vertical-align:top}
th{background:#f0f0f0}
code{font-size:12px}
nav a{margin-right:1em}
.figs{display:flex;flex-wrap:wrap;gap:8px}
figure{margin:0;border:1px solid #ddd;padding:4px}
figure img{width:420px;height:auto;display:block}
figcaption{font-size:12px;color:#555}
.bench{margin:.6em 0;border-top:1px solid #eee;padding-top:.3em;content-visibility:auto;contain-intrinsic-size:auto 180px}
.bench h4{margin:.2em 0;font-size:13px;font-weight:normal}
.bench.regressed h4{color:#b00}
.plot{display:block}
.plot .frame{fill:#fff;stroke:#999}
.plot .band{stroke:none;opacity:.25}
.plot .series{fill:none;stroke-width:1.5}
.plot .baseline{fill:none;stroke:#333;stroke-dasharray:6 3}
.plot .threshold{fill:none;stroke:#c33;stroke-dasharray:2 3}
.plot .regression{fill:#d00;stroke:#600}
.plot text{font-size:10px;fill:#444}
.plot text.off-scale{fill:#c33}
.flagged-summary a{color:#b00;font-weight:bold}
.legend span{margin-right:1em;font-size:12px}
";

/// The colours of the machines' lines.
const PALETTE: [&str; 6] = [
    "#1f5fbf", "#2a9d3a", "#8e44ad", "#d68910", "#148f9b", "#7b7d7d",
];

/// One benchmark's rows, by machine, as (revision index, row).
struct Series<'a> {
    benchmark: &'a str,
    by_machine: BTreeMap<usize, Vec<(usize, &'a Row)>>,
}

const W: f64 = 760.0;
const H: f64 = 150.0;
const LEFT: f64 = 78.0;
const RIGHT: f64 = 10.0;
const TOP: f64 = 8.0;
const BOTTOM: f64 = 22.0;

/// The plot's coordinates: revision index `i` to `x`, value `v` to `y`.
struct Scale {
    n: usize,
    lo: f64,
    hi: f64,
}

impl Scale {
    fn x(&self, i: usize) -> f64 {
        LEFT + (W - LEFT - RIGHT) * i as f64 / (self.n - 1) as f64
    }

    fn y(&self, v: f64) -> f64 {
        TOP + (H - TOP - BOTTOM) * (1.0 - (v - self.lo) / (self.hi - self.lo))
    }

    /// Points as SVG text, the inner points of a flat run dropped (a counter that never changed
    /// is two points, not one per revision: the page stays light at hundreds of benchmarks).
    fn points(&self, it: &mut dyn Iterator<Item = (usize, f64)>) -> String {
        let p: Vec<(String, String)> = it
            .map(|(i, v)| (format!("{:.1}", self.x(i)), format!("{:.1}", self.y(v))))
            .collect();
        let mut out: Vec<String> = Vec::with_capacity(p.len());
        for (k, (px, py)) in p.iter().enumerate() {
            let flat_inner = k > 0 && k + 1 < p.len() && p[k - 1].1 == *py && p[k + 1].1 == *py;
            if !flat_inner {
                out.push(format!("{px},{py}"));
            }
        }
        out.join(" ")
    }
}

/// The value range of a plot (the values with their noise bands and the baselines, padded),
/// the regression thresholds `(value, factor)`, and whether they lie off the scale: a threshold
/// line is drawn where it would not squash the values, within 1.5 times their span above the
/// top; otherwise a note says how far above it is.
fn value_range(series: &Series, n: usize) -> (Scale, Vec<(f64, f64)>, bool) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    let mut include = |v: f64| {
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    };
    let mut thresholds = Vec::new();
    for rows in series.by_machine.values() {
        for (_, r) in rows {
            include(r.value * (1.0 + r.noise));
            include(r.value * (1.0 - r.noise));
            if let Some(b) = r.baseline {
                include(b);
                if let Some(t) = r.threshold {
                    thresholds.push((b * t, t));
                }
            }
        }
    }
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    let span = (hi - lo).max(hi.abs() * 0.02);
    let threshold_off_scale = thresholds.iter().any(|(v, _)| *v > hi + 1.5 * span);
    if !threshold_off_scale {
        for (v, _) in &thresholds {
            hi = hi.max(*v);
        }
    }
    if hi - lo <= f64::EPSILON * hi.abs().max(1.0) * 4.0 {
        let pad = (hi.abs() * 0.01).max(1e-12);
        (lo, hi) = (lo - pad, hi + pad);
    }
    let pad = 0.06 * (hi - lo);
    let scale = Scale {
        n,
        lo: lo - pad,
        hi: hi + pad,
    };
    (scale, thresholds, threshold_off_scale)
}

/// The SVG of one benchmark over `n` revisions, and the number of its flagged rows.
fn plot(
    series: &Series,
    revisions: &[(String, String)],
    repo_url: Option<&str>,
) -> (String, usize) {
    let (scale, thresholds, threshold_off_scale) = value_range(series, revisions.len().max(2));
    let mut svg = String::new();
    let _ = write!(
        svg,
        "<svg class=\"plot\" width=\"{W}\" height=\"{H}\" viewBox=\"0 0 {W} {H}\" role=\"img\" aria-label=\"{}\">",
        escape(&format!("{} over commits", series.benchmark))
    );
    let _ = write!(
        svg,
        "<rect class=\"frame\" x=\"{LEFT}\" y=\"{TOP}\" width=\"{}\" height=\"{}\"/>",
        W - LEFT - RIGHT,
        H - TOP - BOTTOM
    );
    let mut flagged = 0;
    for (m, rows) in &series.by_machine {
        let colour = PALETTE[m % PALETTE.len()];
        machine_lines(&mut svg, rows, colour, &scale, !threshold_off_scale);
        flagged += regression_markers(&mut svg, rows, &scale, repo_url);
    }
    axis_labels(&mut svg, &scale, revisions);
    if threshold_off_scale {
        let t = thresholds.iter().map(|(_, t)| *t).fold(f64::NAN, f64::min);
        let _ = write!(
            svg,
            "<text class=\"off-scale\" x=\"{:.0}\" y=\"{:.0}\" text-anchor=\"end\">threshold {}x the baseline: above this plot</text>",
            W - RIGHT - 4.0,
            TOP + 11.0,
            escape(&num(t))
        );
    }
    svg.push_str("</svg>");
    (svg, flagged)
}

/// One machine's noise band, baseline, threshold (when on the scale) and value line.
fn machine_lines(
    svg: &mut String,
    rows: &[(usize, &Row)],
    colour: &str,
    scale: &Scale,
    draw_threshold: bool,
) {
    if rows.iter().any(|(_, r)| r.noise > 0.0) {
        let upper = rows.iter().map(|(i, r)| (*i, r.value * (1.0 + r.noise)));
        let lower = rows
            .iter()
            .rev()
            .map(|(i, r)| (*i, r.value * (1.0 - r.noise)));
        let _ = write!(
            svg,
            "<polygon class=\"band\" fill=\"{colour}\" points=\"{}\"/>",
            scale.points(&mut upper.chain(lower))
        );
    }
    let baseline: Vec<(usize, f64)> = rows
        .iter()
        .filter_map(|(i, r)| Some((*i, r.baseline?)))
        .collect();
    if !baseline.is_empty() {
        let _ = write!(
            svg,
            "<polyline class=\"baseline\" points=\"{}\"><title>baseline</title></polyline>",
            scale.points(&mut baseline.iter().copied())
        );
    }
    let threshold: Vec<(usize, f64)> = rows
        .iter()
        .filter_map(|(i, r)| Some((*i, r.baseline? * r.threshold?)))
        .collect();
    if !threshold.is_empty() && draw_threshold {
        let _ = write!(
            svg,
            "<polyline class=\"threshold\" points=\"{}\"><title>regression threshold</title></polyline>",
            scale.points(&mut threshold.iter().copied())
        );
    }
    let _ = write!(
        svg,
        "<polyline class=\"series\" stroke=\"{colour}\" points=\"{}\"/>",
        scale.points(&mut rows.iter().map(|(i, r)| (*i, r.value)))
    );
    if rows.len() == 1 {
        let (i, r) = rows[0];
        let _ = write!(
            svg,
            "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"2.5\" fill=\"{colour}\"/>",
            scale.x(i),
            scale.y(r.value)
        );
    }
}

/// A red marker, linked to the revision, at every flagged row; returns their number.
fn regression_markers(
    svg: &mut String,
    rows: &[(usize, &Row)],
    scale: &Scale,
    repo_url: Option<&str>,
) -> usize {
    let mut flagged = 0;
    for (i, r) in rows.iter().filter(|(_, r)| r.regressed) {
        flagged += 1;
        let _ = write!(
            svg,
            "<a href=\"{}\"><circle class=\"regression\" data-rev=\"{}\" cx=\"{:.1}\" cy=\"{:.1}\" r=\"4\"><title>{}</title></circle></a>",
            escape(&rev_href(&r.git_rev, repo_url)),
            escape(&r.git_rev),
            scale.x(*i),
            scale.y(r.value),
            escape(&format!(
                "regression flagged at {} ({}): {}{}",
                r.git_rev,
                r.commit_date,
                num(r.value),
                r.baseline
                    .map(|b| format!(", baseline {}", num(b)))
                    .unwrap_or_default()
            ))
        );
    }
    flagged
}

/// The value range at the left and the first and last commit dates below.
fn axis_labels(svg: &mut String, scale: &Scale, revisions: &[(String, String)]) {
    let date = |i: usize| {
        revisions
            .get(i)
            .map(|(_, d)| d.get(..10).unwrap_or(d).to_string())
            .unwrap_or_default()
    };
    let _ = write!(
        svg,
        "<text x=\"{:.0}\" y=\"{:.0}\" text-anchor=\"end\">{}</text><text x=\"{:.0}\" y=\"{:.0}\" text-anchor=\"end\">{}</text>",
        LEFT - 4.0,
        TOP + 9.0,
        escape(&num(scale.hi)),
        LEFT - 4.0,
        H - BOTTOM,
        escape(&num(scale.lo))
    );
    let _ = write!(
        svg,
        "<text x=\"{LEFT}\" y=\"{:.0}\">{}</text><text x=\"{:.0}\" y=\"{:.0}\" text-anchor=\"end\">{}</text>",
        H - 6.0,
        escape(&date(0)),
        W - RIGHT,
        H - 6.0,
        escape(&date(revisions.len().saturating_sub(1)))
    );
}

/// The figures (`*.png`) of each run directory, as `data:` URIs.
fn figures(records: &[(PathBuf, RunRecord)]) -> Result<String> {
    let mut out = String::new();
    let mut by_experiment: BTreeMap<&str, Vec<&(PathBuf, RunRecord)>> = BTreeMap::new();
    for r in records {
        by_experiment.entry(&r.1.experiment).or_default().push(r);
    }
    let mut count = 0;
    for (experiment, runs) in by_experiment {
        let mut section = String::new();
        for (dir, record) in runs {
            let mut pngs: Vec<PathBuf> = std::fs::read_dir(dir)
                .with_context(|| format!("reading {}", dir.display()))?
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|e| e == "png"))
                .collect();
            pngs.sort();
            for png in pngs {
                let bytes =
                    std::fs::read(&png).with_context(|| format!("reading {}", png.display()))?;
                let name = png.file_name().unwrap_or_default().to_string_lossy();
                let caption = format!("{} {}", record.run_id, name);
                let _ = write!(
                    section,
                    "<figure><img alt=\"{}\" src=\"data:image/png;base64,{}\"><figcaption>{}</figcaption></figure>",
                    escape(&caption),
                    base64::engine::general_purpose::STANDARD.encode(&bytes),
                    escape(&caption)
                );
                count += 1;
            }
        }
        if !section.is_empty() {
            let _ = write!(
                out,
                "<h3>{}</h3>\n<div class=\"figs\">{section}</div>\n",
                escape(experiment)
            );
        }
    }
    if count == 0 {
        out.push_str("<p>The runs given have no figures.</p>\n");
    }
    Ok(out)
}

/// The history section and the list of revisions.
fn history_section(rows: &[Row], repo_url: Option<&str>) -> String {
    let revisions = history::revisions(rows);
    let machines = machine_names(rows);
    let series = series_by_benchmark(rows, &revisions, &machines);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "<section id=\"history\" data-benchmarks=\"{}\" data-revisions=\"{}\">\n<h2>History: {} benchmarks over {} revisions</h2>",
        series.len(),
        revisions.len(),
        series.len(),
        revisions.len()
    );
    out.push_str("<p>Each plot: the value at each revision (ordered by commit date; one line per machine), the shaded noise band <code>value × (1 ± noise)</code>, the baseline (dashed) and the regression threshold (dotted, timings) as recorded at each revision; red markers are the revisions where <code>ctbench bench</code> flagged a regression, linked to the revision.</p>\n");
    machine_legend(&mut out, &machines);
    flagged_table(&mut out, &series, repo_url);
    benchmark_plots(&mut out, &series, &revisions, repo_url);
    out.push_str("</section>\n");
    revisions_table(&mut out, rows, &revisions, repo_url);
    out
}

/// The machines of the history, sorted; a row's machine is its index here.
fn machine_names(rows: &[Row]) -> Vec<&str> {
    let mut m: Vec<&str> = rows.iter().map(|r| r.machine.as_str()).collect();
    m.sort();
    m.dedup();
    m
}

/// One series per (kind, benchmark), in the kinds' order, each machine's rows sorted by
/// revision index.
type SeriesKey<'a> = (usize, &'a str, &'a str);

fn series_by_benchmark<'a>(
    rows: &'a [Row],
    revisions: &[(String, String)],
    machines: &[&str],
) -> BTreeMap<SeriesKey<'a>, Series<'a>> {
    let index: BTreeMap<(&str, &str), usize> = revisions
        .iter()
        .enumerate()
        .map(|(i, (r, d))| ((r.as_str(), d.as_str()), i))
        .collect();
    let mut series: BTreeMap<SeriesKey<'a>, Series<'a>> = BTreeMap::new();
    for r in rows {
        let kind_rank = Kind::parse(&r.kind).map_or(Kind::ALL.len(), |k| k as usize);
        let s = series
            .entry((kind_rank, r.kind.as_str(), r.benchmark.as_str()))
            .or_insert_with(|| Series {
                benchmark: &r.benchmark,
                by_machine: BTreeMap::new(),
            });
        let m = machines.binary_search(&r.machine.as_str()).unwrap_or(0);
        let i = index[&(r.git_rev.as_str(), r.commit_date.as_str())];
        s.by_machine.entry(m).or_default().push((i, r));
    }
    for s in series.values_mut() {
        for v in s.by_machine.values_mut() {
            v.sort_by_key(|(i, _)| *i);
        }
    }
    series
}

/// The colour legend of the machines, when there is more than one.
fn machine_legend(out: &mut String, machines: &[&str]) {
    if machines.len() <= 1 {
        return;
    }
    out.push_str("<p class=\"legend\">");
    for (m, name) in machines.iter().enumerate() {
        let _ = write!(
            out,
            "<span style=\"color:{}\">&#9644; {}</span>",
            PALETTE[m % PALETTE.len()],
            escape(name)
        );
    }
    out.push_str("</p>\n");
}

/// The flagged benchmarks first, as a table of links to their plots and revisions.
fn flagged_table(out: &mut String, series: &BTreeMap<SeriesKey, Series>, repo_url: Option<&str>) {
    let flagged_rows: Vec<(usize, &Row)> = series
        .values()
        .enumerate()
        .flat_map(|(b, s)| {
            s.by_machine
                .values()
                .flatten()
                .filter(|(_, r)| r.regressed)
                .map(move |(_, r)| (b, *r))
        })
        .collect();
    if flagged_rows.is_empty() {
        out.push_str("<p>No regression was flagged in this history.</p>\n");
        return;
    }
    let _ = writeln!(
        out,
        "<h3>Flagged regressions ({})</h3>\n<table id=\"regressions\"><tr><th>benchmark</th><th>kind</th><th>revision</th><th>commit date</th><th>value</th><th>baseline</th><th>ratio</th></tr>",
        flagged_rows.len()
    );
    for (b, r) in flagged_rows {
        let _ = writeln!(
            out,
            "<tr><td><a href=\"#b-{b}\">{}</a></td><td>{}</td><td><a href=\"{}\"><code>{}</code></a></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            escape(&r.benchmark),
            escape(&r.kind),
            escape(&rev_href(&r.git_rev, repo_url)),
            escape(&r.git_rev),
            escape(&r.commit_date),
            num(r.value),
            r.baseline.map(num).unwrap_or_else(|| "-".into()),
            r.baseline
                .map(|b| format!("{:.3}", r.value / b))
                .unwrap_or_else(|| "-".into())
        );
    }
    out.push_str("</table>\n");
}

/// One plot per series, grouped under a heading per kind; the counters of each experiment
/// in a collapsed block.
fn benchmark_plots(
    out: &mut String,
    series: &BTreeMap<SeriesKey, Series>,
    revisions: &[(String, String)],
    repo_url: Option<&str>,
) {
    let mut group = String::new();
    let mut open_details = false;
    for (b, ((_, kind, _), s)) in series.iter().enumerate() {
        let experiment = s.benchmark.split('/').next().unwrap_or("");
        let heading = if *kind == "counter" {
            format!("counter: {experiment}")
        } else {
            (*kind).to_string()
        };
        if heading != group {
            if open_details {
                out.push_str("</details>\n");
                open_details = false;
            }
            if *kind == "counter" {
                let _ = writeln!(
                    out,
                    "<details class=\"counters\"><summary>Counters of {} (deterministic)</summary>",
                    escape(experiment)
                );
                open_details = true;
            } else {
                let _ = writeln!(out, "<h3>{}</h3>", escape(kind));
            }
            group = heading;
        }
        benchmark_plot(out, b, kind, s, revisions, repo_url);
    }
    if open_details {
        out.push_str("</details>\n");
    }
}

/// Series `b`'s plot under a heading with its latest value and its flagged revisions.
fn benchmark_plot(
    out: &mut String,
    b: usize,
    kind: &str,
    s: &Series,
    revisions: &[(String, String)],
    repo_url: Option<&str>,
) {
    let (svg, flagged) = plot(s, revisions, repo_url);
    let latest = s
        .by_machine
        .values()
        .filter_map(|v| v.last())
        .max_by_key(|(i, _)| *i)
        .map(|(_, r)| *r);
    let summary = latest
        .map(|r| {
            format!(
                "latest {}{}{}",
                num(r.value),
                if r.noise > 0.0 {
                    format!(" ± {:.1} %", 100.0 * r.noise)
                } else {
                    String::new()
                },
                r.baseline
                    .map(|b| format!(", baseline {}", num(b)))
                    .unwrap_or_default()
            )
        })
        .unwrap_or_default();
    let _ = writeln!(
        out,
        "<div class=\"bench{}\" id=\"b-{b}\" data-benchmark=\"{}\" data-kind=\"{}\" data-flagged=\"{flagged}\"><h4><code>{}</code> ({}): {}{}</h4>{svg}</div>",
        if flagged > 0 { " regressed" } else { "" },
        escape(s.benchmark),
        escape(kind),
        escape(s.benchmark),
        escape(kind),
        escape(&summary),
        if flagged > 0 {
            format!(", flagged at {flagged} revision{}", if flagged == 1 { "" } else { "s" })
        } else {
            String::new()
        }
    );
}

/// The revisions, newest first: machines, toolchains and the number of flagged rows.
fn revisions_table(
    out: &mut String,
    rows: &[Row],
    revisions: &[(String, String)],
    repo_url: Option<&str>,
) {
    out.push_str("<section id=\"revisions\"><h2>Revisions</h2>\n<table><tr><th>revision</th><th>commit date</th><th>machines</th><th>toolchain</th><th>flagged</th></tr>\n");
    for (rev, date) in revisions.iter().rev() {
        let of_rev: Vec<&Row> = rows
            .iter()
            .filter(|r| &r.git_rev == rev && &r.commit_date == date)
            .collect();
        let join = |f: &dyn Fn(&Row) -> &str| {
            let mut v: Vec<&str> = of_rev.iter().map(|r| f(r)).collect();
            v.sort();
            v.dedup();
            escape(&v.join("; "))
        };
        let rev_cell = match repo_url {
            Some(_) => format!(
                "<a href=\"{}\"><code>{}</code></a>",
                escape(&rev_href(rev, repo_url)),
                escape(rev)
            ),
            None => format!("<code>{}</code>", escape(rev)),
        };
        let _ = writeln!(
            out,
            "<tr id=\"{}\"><td>{rev_cell}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            rev_anchor(rev),
            escape(date),
            join(&|r| &r.machine),
            join(&|r| &r.toolchain),
            of_rev.iter().filter(|r| r.regressed).count()
        );
    }
    out.push_str("</table></section>\n");
}

/// The whole page.
pub fn render(options: &HtmlOptions) -> Result<String> {
    if options.dirs.is_empty() && options.history.is_none() {
        bail!("report --format html: give run directories, --history DIR, or both");
    }
    let records = if options.dirs.is_empty() {
        Vec::new()
    } else {
        crate::report::collect_records(&options.dirs)?
    };
    if !options.dirs.is_empty() && records.is_empty() {
        bail!(
            "no run records under {}",
            options
                .dirs
                .iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let rows = match &options.history {
        Some(dir) => history::read(dir)?,
        None => Vec::new(),
    };
    let mut page = String::new();
    page.push_str("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<link rel=\"icon\" href=\"data:,\">\n<title>ctbench report</title>\n<style>");
    page.push_str(STYLE);
    page.push_str("</style></head><body>\n<h1>ctbench report</h1>\n");
    let experiments: Vec<&str> = {
        let mut e: Vec<&str> = records.iter().map(|(_, r)| r.experiment.as_str()).collect();
        e.dedup();
        e
    };
    let _ = writeln!(
        page,
        "<p>{} runs of {} experiment{}{}; built by ctbench {}.</p>",
        records.len(),
        experiments.len(),
        if experiments.len() == 1 { "" } else { "s" },
        if options.history.is_some() {
            format!(
                "; a history of {} rows over {} revisions",
                rows.len(),
                history::revisions(&rows).len()
            )
        } else {
            String::new()
        },
        escape(crate::runner::GIT_REV)
    );
    if options.history.is_some() {
        let flagged: Vec<&Row> = rows.iter().filter(|r| r.regressed).collect();
        let mut benches: Vec<&str> = flagged.iter().map(|r| r.benchmark.as_str()).collect();
        benches.sort();
        benches.dedup();
        let _ = writeln!(
            page,
            "<p class=\"flagged-summary\">{}</p>",
            if flagged.is_empty() {
                "No regression flagged in the history.".to_string()
            } else {
                format!(
                    "<a href=\"#regressions\">{} benchmark{} flagged</a> at {} revision{} of the history.",
                    benches.len(),
                    if benches.len() == 1 { "" } else { "s" },
                    flagged.len(),
                    if flagged.len() == 1 { "" } else { "s" }
                )
            }
        );
    }
    page.push_str("<nav><a href=\"#runs\">Runs</a><a href=\"#figures\">Figures</a><a href=\"#history\">History</a><a href=\"#revisions\">Revisions</a></nav>\n");
    page.push_str("<section id=\"runs\"><h2>Runs: the summary over seeds, Table 1 and the provenance ledger</h2>\n");
    if records.is_empty() {
        page.push_str("<p>No run directories were given.</p>\n");
    } else {
        page.push_str(&markdown_to_html(&crate::report::render(
            &records,
            crate::report::Format::Markdown,
        )?));
    }
    page.push_str("</section>\n<section id=\"figures\"><h2>Figures</h2>\n");
    page.push_str(&figures(&records)?);
    page.push_str("</section>\n");
    if options.history.is_some() {
        page.push_str(&history_section(&rows, options.repo_url.as_deref()));
    } else {
        page.push_str("<section id=\"history\" data-benchmarks=\"0\"><h2>History</h2><p>No history given (<code>--history DIR</code>).</p></section>\n<section id=\"revisions\"></section>\n");
    }
    page.push_str("</body></html>\n");
    Ok(page)
}
