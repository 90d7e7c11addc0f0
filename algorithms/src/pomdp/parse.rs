//! Reader and writer of Cassandra's `.pomdp` text format (the format of `pomdp-solve`, used
//! by most published POMDP benchmark files).
//!
//! Grammar covered (whitespace, including newlines, separates tokens; `#` starts a comment):
//!
//! ```text
//! discount: %f
//! values: [ reward | cost ]
//! states: [ %d | <names> ]            (actions:, observations: alike)
//! start: <|S| probabilities> | uniform | <state>
//! start include: <states>             start exclude: <states>
//! T: <a> : <s> : <s'> %f              (one entry)
//! T: <a> : <s>   <|S| probabilities> | uniform | reset
//! T: <a>         <|S| x |S| matrix>   | uniform | identity | reset
//! O: <a> : <s'> : <o> %f
//! O: <a> : <s'>  <|O| probabilities> | uniform
//! O: <a>         <|S| x |O| matrix>   | uniform | identity
//! R: <a> : <s> : <s'> : <o> %f
//! R: <a> : <s> : <s'>   <|O| values>
//! R: <a> : <s>          <|S| x |O| values>
//! ```
//!
//! `<a>`, `<s>`, ... are a name, a 0-based index, or `*` (all). The preamble (`discount`,
//! `values`, `states`, `actions`, `observations`) comes first; `discount` and the three sets
//! are required, `values` defaults to `reward` and `start` to uniform. Later entries override
//! earlier ones. `reset` makes a row the start distribution.
//!
//! After the whole file is read, every `T(. | s, a)` and `Z(. | s', a)` row must sum to 1
//! within [`PARSE_ROW_TOLERANCE`] (the tolerance of `pomdp-solve`, since published files
//! print probabilities to 4-6 digits); rows that miss 1 by more than
//! [`PROBABILITY_TOLERANCE`] but less than that are rescaled to sum to 1, and a row outside it
//! is an error naming the line of the last entry that wrote it. The reward
//! `R(a, s, s', o)` is reduced to its expectation
//! `R(s, a) = sum_s' T(s' | s, a) sum_o Z(o | s', a) R(a, s, s', o)`; `values: cost` negates it.

use std::collections::HashSet;
use thiserror::Error;

use super::model::{PomdpModel, ValueKind, PROBABILITY_TOLERANCE};

/// Rows of `T`, `Z` and the start distribution read from a file may miss 1 by this much.
pub const PARSE_ROW_TOLERANCE: f64 = 1e-5;

/// A malformed `.pomdp` file: `source:line: message` (the line is 1-based; it is absent for
/// problems of the file as a whole, such as a missing `discount:`).
#[derive(Clone, Debug, PartialEq, Eq, Error)]
#[error("{source_name}{}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct PomdpParseError {
    pub source_name: String,
    pub line: Option<usize>,
    pub message: String,
}

/// The most entries of the dense tables `T` and `O`, `|A| |S| (|S| + |O|)` (80 MB of `f64`):
/// a file beyond it is rejected before anything is allocated, rather than exhausting memory or
/// time (found by the harness's fuzzing). Chosen here: ten times Cassandra's `tag` (870 states,
/// 5 actions, 30 observations: 3.9e6 entries), the largest classic benchmark.
pub const MAX_TABLE_ENTRIES: usize = 10_000_000;

/// A sum for a message: rounded to 9 decimals, so that `0.85 + 0.2` shows as `1.05`.
fn short(x: f64) -> f64 {
    (x * 1e9).round() / 1e9
}

#[derive(Clone, Copy, Debug)]
struct Token<'a> {
    text: &'a str,
    line: usize,
}

fn tokenize(text: &str) -> Vec<Token<'_>> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let content = raw.split('#').next().unwrap_or("");
        for word in content.split_whitespace() {
            let mut rest = word;
            while let Some(p) = rest.find(':') {
                if p > 0 {
                    out.push(Token {
                        text: &rest[..p],
                        line,
                    });
                }
                out.push(Token { text: ":", line });
                rest = &rest[p + 1..];
            }
            if !rest.is_empty() {
                out.push(Token { text: rest, line });
            }
        }
    }
    out
}

/// A number token: digits, an optional sign, point and exponent (not `inf` or `nan`).
fn number(text: &str) -> Option<f64> {
    let first = text.chars().next()?;
    if !(first.is_ascii_digit() || matches!(first, '+' | '-' | '.')) {
        return None;
    }
    if !text
        .chars()
        .all(|c| c.is_ascii_digit() || matches!(c, '+' | '-' | '.' | 'e' | 'E'))
    {
        return None;
    }
    text.parse::<f64>().ok().filter(|v| v.is_finite())
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Kind {
    State,
    Action,
    Observation,
}

impl Kind {
    fn word(self) -> &'static str {
        match self {
            Kind::State => "state",
            Kind::Action => "action",
            Kind::Observation => "observation",
        }
    }
}

/// `*` or one index.
#[derive(Clone, Copy, Debug)]
enum Sel {
    All,
    One(usize),
}

impl Sel {
    fn range(self, n: usize) -> std::ops::Range<usize> {
        match self {
            Sel::All => 0..n,
            Sel::One(i) => i..i + 1,
        }
    }
}

/// The reward entries of one `(a, s)` pair.
#[derive(Clone, Debug)]
enum RewardBlock {
    /// The same value for every `(s', o)`.
    Const(f64),
    /// `[s' * |O| + o]`.
    Dense(Vec<f64>),
}

struct Tables {
    ns: usize,
    na: usize,
    no: usize,
    t: Vec<f64>,
    z: Vec<f64>,
    r: Vec<RewardBlock>,
    t_line: Vec<Option<usize>>,
    z_line: Vec<Option<usize>>,
}

struct Parser<'a> {
    source: &'a str,
    toks: Vec<Token<'a>>,
    pos: usize,
    discount: Option<f64>,
    values: Option<ValueKind>,
    states: Option<Vec<String>>,
    actions: Option<Vec<String>>,
    observations: Option<Vec<String>>,
    start: Option<(Vec<f64>, usize)>,
    tables: Option<Tables>,
}

type Res<T> = Result<T, PomdpParseError>;

const STATEMENTS: [&str; 8] = [
    "discount",
    "values",
    "states",
    "actions",
    "observations",
    "T",
    "O",
    "R",
];

impl<'a> Parser<'a> {
    fn error(&self, line: Option<usize>, message: impl Into<String>) -> PomdpParseError {
        PomdpParseError {
            source_name: self.source.to_string(),
            line,
            message: message.into(),
        }
    }

    /// An error at the current token (or at the last line, at the end of the file).
    fn error_here(&self, message: impl Into<String>) -> PomdpParseError {
        let line = self.toks.get(self.pos).or(self.toks.last()).map(|t| t.line);
        self.error(line, message)
    }

    fn peek(&self) -> Option<&'a str> {
        self.toks.get(self.pos).map(|t| t.text)
    }

    fn peek_at(&self, i: usize) -> Option<&'a str> {
        self.toks.get(i).map(|t| t.text)
    }

    fn found(&self) -> String {
        match self.peek() {
            Some(t) => format!("'{t}'"),
            None => "the end of the file".to_string(),
        }
    }

    /// Whether a statement starts at token `i`.
    fn statement_at(&self, i: usize) -> bool {
        match self.peek_at(i) {
            Some("start") => matches!(self.peek_at(i + 1), Some(":" | "include" | "exclude")),
            Some(w) => STATEMENTS.contains(&w) && self.peek_at(i + 1) == Some(":"),
            None => false,
        }
    }

    fn at_statement_or_end(&self) -> bool {
        self.pos >= self.toks.len() || self.statement_at(self.pos)
    }

    fn expect(&mut self, text: &str, after: &str) -> Res<()> {
        if self.peek() == Some(text) {
            self.pos += 1;
            Ok(())
        } else {
            Err(self.error_here(format!(
                "expected '{text}' after {after}, found {}",
                self.found()
            )))
        }
    }

    fn names(&self, kind: Kind) -> Res<&Vec<String>> {
        let (list, word) = match kind {
            Kind::State => (&self.states, "states"),
            Kind::Action => (&self.actions, "actions"),
            Kind::Observation => (&self.observations, "observations"),
        };
        list.as_ref()
            .ok_or_else(|| self.error_here(format!("'{word}:' must be declared before this entry")))
    }

    fn parse(mut self) -> Res<PomdpModel> {
        while self.pos < self.toks.len() {
            let tok = self.toks[self.pos];
            if !self.statement_at(self.pos) {
                return Err(self.error(
                    Some(tok.line),
                    format!(
                        "expected an entry such as 'T:' or 'states:', found '{}'",
                        tok.text
                    ),
                ));
            }
            self.pos += 1;
            match tok.text {
                "discount" => {
                    self.preamble("discount")?;
                    self.pos += 1;
                    let d = self.number("a discount")?;
                    if !(0.0..=1.0).contains(&d) {
                        return Err(self.error(
                            Some(tok.line),
                            format!("the discount {d} is outside [0, 1]"),
                        ));
                    }
                    self.discount = Some(d);
                }
                "values" => {
                    self.preamble("values")?;
                    self.pos += 1;
                    self.values = Some(match self.peek() {
                        Some("reward") => ValueKind::Reward,
                        Some("cost") => ValueKind::Cost,
                        _ => {
                            return Err(self.error_here(format!(
                                "expected 'reward' or 'cost', found {}",
                                self.found()
                            )))
                        }
                    });
                    self.pos += 1;
                }
                "states" | "actions" | "observations" => {
                    self.preamble(tok.text)?;
                    self.pos += 1;
                    let kind = match tok.text {
                        "states" => Kind::State,
                        "actions" => Kind::Action,
                        _ => Kind::Observation,
                    };
                    let list = self.name_list(kind)?;
                    match kind {
                        Kind::State => self.states = Some(list),
                        Kind::Action => self.actions = Some(list),
                        Kind::Observation => self.observations = Some(list),
                    }
                }
                "start" => self.start_entry(tok.line)?,
                "T" => {
                    self.pos += 1;
                    self.ensure_tables()?;
                    self.transition_entry(tok.line)?;
                }
                "O" => {
                    self.pos += 1;
                    self.ensure_tables()?;
                    self.observation_entry(tok.line)?;
                }
                "R" => {
                    self.pos += 1;
                    self.ensure_tables()?;
                    self.reward_entry()?;
                }
                _ => unreachable!("statement_at accepts only these"),
            }
            if !self.at_statement_or_end() {
                return Err(self.error_here(format!(
                    "unexpected {} after a complete '{}' entry",
                    self.found(),
                    tok.text
                )));
            }
        }
        self.finish()
    }

    fn preamble(&self, word: &str) -> Res<()> {
        if self.tables.is_some() || self.start.is_some() {
            return Err(self.error_here(format!(
                "'{word}:' must come before the start, T, O and R entries"
            )));
        }
        Ok(())
    }

    fn number(&mut self, what: &str) -> Res<f64> {
        match self.peek().and_then(number) {
            Some(v) => {
                self.pos += 1;
                Ok(v)
            }
            None => Err(self.error_here(format!("expected {what}, found {}", self.found()))),
        }
    }

    fn probability(&mut self) -> Res<f64> {
        let v = self.number("a probability")?;
        if !(0.0..=1.0).contains(&v) {
            self.pos -= 1;
            return Err(self.error_here(format!("the probability {v} is outside [0, 1]")));
        }
        Ok(v)
    }

    fn probabilities(&mut self, n: usize) -> Res<Vec<f64>> {
        (0..n).map(|_| self.probability()).collect()
    }

    fn name_list(&mut self, kind: Kind) -> Res<Vec<String>> {
        let word = kind.word();
        if let Some(t) = self.peek() {
            if t.chars().all(|c| c.is_ascii_digit())
                && (self.pos + 1 >= self.toks.len() || self.statement_at(self.pos + 1))
            {
                let n: usize = t.parse().map_err(|_| {
                    self.error_here(format!("the number of {word}s '{t}' is too large"))
                })?;
                if n == 0 {
                    return Err(self.error_here(format!("a POMDP needs at least one {word}")));
                }
                if n > MAX_TABLE_ENTRIES {
                    return Err(self.error_here(format!(
                        "{n} {word}s: more than the dense tables can hold ({MAX_TABLE_ENTRIES} entries)"
                    )));
                }
                self.pos += 1;
                return Ok((0..n).map(|i| i.to_string()).collect());
            }
        }
        let mut names = Vec::new();
        let mut seen = HashSet::new();
        while !self.at_statement_or_end() {
            let t = self.toks[self.pos].text;
            if t == ":" || t == "*" || t.starts_with(|c: char| c.is_ascii_digit()) {
                return Err(self.error_here(format!(
                    "expected a {word} name (not beginning with a digit), found '{t}'"
                )));
            }
            if !seen.insert(t) {
                return Err(self.error_here(format!("duplicate {word} name '{t}'")));
            }
            names.push(t.to_string());
            self.pos += 1;
        }
        if names.is_empty() {
            return Err(self.error_here(format!(
                "expected a number or a list of {word} names, found {}",
                self.found()
            )));
        }
        Ok(names)
    }

    /// One name, index or `*`.
    fn selector(&mut self, kind: Kind) -> Res<Sel> {
        let word = kind.word();
        let names = self.names(kind)?;
        let n = names.len();
        let Some(t) = self.peek() else {
            return Err(self.error_here(format!("expected a {word}, found the end of the file")));
        };
        let sel = if t == "*" {
            Sel::All
        } else if t.chars().all(|c| c.is_ascii_digit()) {
            match t.parse::<usize>() {
                Ok(i) if i < n => Sel::One(i),
                _ => {
                    return Err(
                        self.error_here(format!("{word} index {t} is out of range ({n} {word}s)"))
                    )
                }
            }
        } else if let Some(i) = names.iter().position(|x| x == t) {
            Sel::One(i)
        } else {
            return Err(self.error_here(format!("unknown {word} '{t}'")));
        };
        self.pos += 1;
        Ok(sel)
    }

    fn ensure_tables(&mut self) -> Res<()> {
        if self.tables.is_some() {
            return Ok(());
        }
        let ns = self.names(Kind::State)?.len();
        let na = self.names(Kind::Action)?.len();
        let no = self.names(Kind::Observation)?.len();
        let entries = (ns as u128) * (ns as u128 + no as u128) * (na as u128);
        if entries > MAX_TABLE_ENTRIES as u128 {
            return Err(self.error_here(format!(
                "{ns} states, {na} actions and {no} observations need {entries} table entries \
                 (|A| |S| (|S| + |O|)); the dense tables hold at most {MAX_TABLE_ENTRIES}"
            )));
        }
        self.tables = Some(Tables {
            ns,
            na,
            no,
            t: vec![0.0; na * ns * ns],
            z: vec![0.0; na * ns * no],
            r: vec![RewardBlock::Const(0.0); na * ns],
            t_line: vec![None; na * ns],
            z_line: vec![None; na * ns],
        });
        Ok(())
    }

    fn start_distribution(&self) -> Vec<f64> {
        match &self.start {
            Some((b, _)) => b.clone(),
            None => {
                let n = self.states.as_ref().map_or(1, Vec::len);
                vec![1.0 / n as f64; n]
            }
        }
    }

    fn start_entry(&mut self, line: usize) -> Res<()> {
        if self.start.is_some() {
            return Err(self.error(Some(line), "the start distribution is given twice"));
        }
        if self.tables.is_some() {
            return Err(self.error(
                Some(line),
                "'start:' must come before the T, O and R entries",
            ));
        }
        let ns = self.names(Kind::State)?.len();
        let b = match self.peek() {
            Some(":") => {
                self.pos += 1;
                match self.peek() {
                    Some("uniform") => {
                        self.pos += 1;
                        vec![1.0 / ns as f64; ns]
                    }
                    Some(t) if number(t).is_some() => {
                        let first = self.pos;
                        let mut count = 0;
                        while self.peek().and_then(number).is_some() {
                            self.pos += 1;
                            count += 1;
                        }
                        self.pos = first;
                        if count == ns {
                            let b = self.probabilities(ns)?;
                            let sum: f64 = b.iter().sum();
                            if (sum - 1.0).abs() > PARSE_ROW_TOLERANCE {
                                return Err(self.error(
                                    Some(line),
                                    format!("the start distribution sums to {}, not 1", short(sum)),
                                ));
                            }
                            if (sum - 1.0).abs() > PROBABILITY_TOLERANCE {
                                b.iter().map(|p| p / sum).collect()
                            } else {
                                b
                            }
                        } else if count == 1 && t.chars().all(|c| c.is_ascii_digit()) {
                            let Sel::One(i) = self.selector(Kind::State)? else {
                                unreachable!()
                            };
                            let mut b = vec![0.0; ns];
                            b[i] = 1.0;
                            b
                        } else {
                            return Err(self.error(
                                Some(line),
                                format!("expected {ns} start probabilities, found {count} numbers"),
                            ));
                        }
                    }
                    _ => match self.selector(Kind::State)? {
                        Sel::One(i) => {
                            let mut b = vec![0.0; ns];
                            b[i] = 1.0;
                            b
                        }
                        Sel::All => vec![1.0 / ns as f64; ns],
                    },
                }
            }
            Some(w @ ("include" | "exclude")) => {
                self.pos += 1;
                self.expect(":", &format!("'start {w}'"))?;
                let mut chosen = vec![false; ns];
                let mut any = false;
                while !self.at_statement_or_end() {
                    for i in self.selector(Kind::State)?.range(ns) {
                        chosen[i] = true;
                    }
                    any = true;
                }
                if !any {
                    return Err(self.error_here(format!(
                        "expected states after 'start {w}:', found {}",
                        self.found()
                    )));
                }
                if w == "exclude" {
                    chosen.iter_mut().for_each(|c| *c = !*c);
                }
                let k = chosen.iter().filter(|&&c| c).count();
                if k == 0 {
                    return Err(self.error(
                        Some(line),
                        format!("'start {w}:' leaves no state to start in"),
                    ));
                }
                chosen
                    .iter()
                    .map(|&c| if c { 1.0 / k as f64 } else { 0.0 })
                    .collect()
            }
            _ => {
                return Err(self.error_here(format!(
                    "expected ':', 'include' or 'exclude' after 'start', found {}",
                    self.found()
                )))
            }
        };
        self.start = Some((b, line));
        Ok(())
    }

    /// A row of `n` probabilities, or `uniform` (or `reset`, for T).
    fn prob_row(&mut self, n: usize, allow_reset: bool) -> Res<Vec<f64>> {
        match self.peek() {
            Some("uniform") => {
                self.pos += 1;
                Ok(vec![1.0 / n as f64; n])
            }
            Some("reset") if allow_reset => {
                self.pos += 1;
                Ok(self.start_distribution())
            }
            _ => self.probabilities(n),
        }
    }

    /// A `rows x cols` matrix of probabilities, or `uniform`, `identity` (square only) or
    /// `reset` (T only).
    fn prob_matrix(&mut self, rows: usize, cols: usize, allow_reset: bool) -> Res<Vec<f64>> {
        match self.peek() {
            Some("uniform") => {
                self.pos += 1;
                Ok(vec![1.0 / cols as f64; rows * cols])
            }
            Some("identity") => {
                if rows != cols {
                    return Err(self.error_here(format!(
                        "'identity' needs a square matrix, this one is {rows} x {cols}"
                    )));
                }
                self.pos += 1;
                Ok((0..rows * cols)
                    .map(|k| f64::from(u8::from(k / cols == k % cols)))
                    .collect())
            }
            Some("reset") if allow_reset => {
                self.pos += 1;
                Ok(self.start_distribution().repeat(rows))
            }
            _ => self.probabilities(rows * cols),
        }
    }

    fn transition_entry(&mut self, line: usize) -> Res<()> {
        let a = self.selector(Kind::Action)?;
        let ns = self.tables.as_ref().expect("tables").ns;
        let na = self.tables.as_ref().expect("tables").na;
        // (start-state selector, values: a full row per start state)
        let (s_sel, rows): (Sel, Vec<f64>) = if self.peek() == Some(":") {
            self.pos += 1;
            let s = self.selector(Kind::State)?;
            if self.peek() == Some(":") {
                self.pos += 1;
                let s2 = self.selector(Kind::State)?;
                let p = self.probability()?;
                let tb = self.tables.as_mut().expect("tables");
                for ai in a.range(na) {
                    for si in s.range(ns) {
                        let base = (ai * ns + si) * ns;
                        for j in s2.range(ns) {
                            tb.t[base + j] = p;
                        }
                        tb.t_line[ai * ns + si] = Some(line);
                    }
                }
                return Ok(());
            }
            (s, self.prob_row(ns, true)?)
        } else {
            (Sel::All, self.prob_matrix(ns, ns, true)?)
        };
        let tb = self.tables.as_mut().expect("tables");
        let whole = matches!(s_sel, Sel::All) && rows.len() == ns * ns;
        for ai in a.range(na) {
            for si in s_sel.range(ns) {
                let row = if whole {
                    &rows[si * ns..(si + 1) * ns]
                } else {
                    &rows[..]
                };
                let base = (ai * ns + si) * ns;
                tb.t[base..base + ns].copy_from_slice(row);
                tb.t_line[ai * ns + si] = Some(line);
            }
        }
        Ok(())
    }

    fn observation_entry(&mut self, line: usize) -> Res<()> {
        let a = self.selector(Kind::Action)?;
        let (ns, na, no) = {
            let tb = self.tables.as_ref().expect("tables");
            (tb.ns, tb.na, tb.no)
        };
        let (s_sel, rows): (Sel, Vec<f64>) = if self.peek() == Some(":") {
            self.pos += 1;
            let s2 = self.selector(Kind::State)?;
            if self.peek() == Some(":") {
                self.pos += 1;
                let o = self.selector(Kind::Observation)?;
                let p = self.probability()?;
                let tb = self.tables.as_mut().expect("tables");
                for ai in a.range(na) {
                    for si in s2.range(ns) {
                        let base = (ai * ns + si) * no;
                        for oi in o.range(no) {
                            tb.z[base + oi] = p;
                        }
                        tb.z_line[ai * ns + si] = Some(line);
                    }
                }
                return Ok(());
            }
            (s2, self.prob_row(no, false)?)
        } else {
            (Sel::All, self.prob_matrix(ns, no, false)?)
        };
        let tb = self.tables.as_mut().expect("tables");
        let whole = matches!(s_sel, Sel::All) && rows.len() == ns * no;
        for ai in a.range(na) {
            for si in s_sel.range(ns) {
                let row = if whole {
                    &rows[si * no..(si + 1) * no]
                } else {
                    &rows[..]
                };
                let base = (ai * ns + si) * no;
                tb.z[base..base + no].copy_from_slice(row);
                tb.z_line[ai * ns + si] = Some(line);
            }
        }
        Ok(())
    }

    fn reward_entry(&mut self) -> Res<()> {
        let a = self.selector(Kind::Action)?;
        self.expect(":", "the action of an R entry")?;
        let s = self.selector(Kind::State)?;
        let (ns, na, no) = {
            let tb = self.tables.as_ref().expect("tables");
            (tb.ns, tb.na, tb.no)
        };
        if self.peek() != Some(":") {
            // R: a : s  followed by an |S| x |O| matrix.
            let m = (0..ns * no)
                .map(|_| self.number("a reward value"))
                .collect::<Res<Vec<f64>>>()?;
            let tb = self.tables.as_mut().expect("tables");
            for ai in a.range(na) {
                for si in s.range(ns) {
                    tb.r[ai * ns + si] = RewardBlock::Dense(m.clone());
                }
            }
            return Ok(());
        }
        self.pos += 1;
        let s2 = self.selector(Kind::State)?;
        let values: Vec<f64>;
        let o_sel: Sel;
        if self.peek() == Some(":") {
            self.pos += 1;
            o_sel = self.selector(Kind::Observation)?;
            values = vec![self.number("a reward value")?];
        } else {
            // R: a : s : s'  followed by |O| values.
            o_sel = Sel::All;
            values = (0..no)
                .map(|_| self.number("a reward value"))
                .collect::<Res<Vec<f64>>>()?;
        }
        let tb = self.tables.as_mut().expect("tables");
        for ai in a.range(na) {
            for si in s.range(ns) {
                let block = &mut tb.r[ai * ns + si];
                if values.len() == 1 && matches!((s2, o_sel), (Sel::All, Sel::All)) {
                    *block = RewardBlock::Const(values[0]);
                    continue;
                }
                if let RewardBlock::Const(c) = *block {
                    *block = RewardBlock::Dense(vec![c; ns * no]);
                }
                let RewardBlock::Dense(d) = block else {
                    unreachable!()
                };
                for j in s2.range(ns) {
                    for (k, o) in o_sel.range(no).enumerate() {
                        d[j * no + o] = if values.len() == 1 {
                            values[0]
                        } else {
                            values[k]
                        };
                    }
                }
            }
        }
        Ok(())
    }

    fn finish(mut self) -> Res<PomdpModel> {
        let discount = self
            .discount
            .ok_or_else(|| self.error(None, "missing 'discount:'"))?;
        for (have, word) in [
            (self.states.is_some(), "states"),
            (self.actions.is_some(), "actions"),
            (self.observations.is_some(), "observations"),
        ] {
            if !have {
                return Err(self.error(None, format!("missing '{word}:'")));
            }
        }
        self.ensure_tables()?;
        let start = self.start_distribution();
        let states = self.states.take().expect("checked");
        let actions = self.actions.take().expect("checked");
        let observations = self.observations.take().expect("checked");
        let mut tb = self.tables.take().expect("ensured");
        let (ns, na, no) = (tb.ns, tb.na, tb.no);
        let row_error =
            |table: &str, a: usize, s: usize, role: &str, sum: f64, line: Option<usize>| {
                let message = match line {
                    Some(_) => format!(
                        "{table} row for action '{}' and {role} '{}' sums to {}, not 1",
                        actions[a],
                        states[s],
                        short(sum)
                    ),
                    None => format!(
                        "{table} row for action '{}' and {role} '{}' is never given",
                        actions[a], states[s]
                    ),
                };
                PomdpParseError {
                    source_name: self.source.to_string(),
                    line,
                    message,
                }
            };
        for a in 0..na {
            for s in 0..ns {
                let row = &mut tb.t[(a * ns + s) * ns..(a * ns + s + 1) * ns];
                let sum: f64 = row.iter().sum();
                if (sum - 1.0).abs() > PARSE_ROW_TOLERANCE {
                    return Err(row_error(
                        "T",
                        a,
                        s,
                        "start state",
                        sum,
                        tb.t_line[a * ns + s],
                    ));
                }
                if (sum - 1.0).abs() > PROBABILITY_TOLERANCE {
                    row.iter_mut().for_each(|p| *p /= sum);
                }
            }
        }
        for a in 0..na {
            for s in 0..ns {
                let row = &mut tb.z[(a * ns + s) * no..(a * ns + s + 1) * no];
                let sum: f64 = row.iter().sum();
                if (sum - 1.0).abs() > PARSE_ROW_TOLERANCE {
                    return Err(row_error(
                        "O",
                        a,
                        s,
                        "end state",
                        sum,
                        tb.z_line[a * ns + s],
                    ));
                }
                if (sum - 1.0).abs() > PROBABILITY_TOLERANCE {
                    row.iter_mut().for_each(|p| *p /= sum);
                }
            }
        }
        let kind = self.values.unwrap_or_default();
        let sign = if kind == ValueKind::Cost { -1.0 } else { 1.0 };
        let t = &tb.t;
        let z = &tb.z;
        let r = &tb.r;
        let mut model = PomdpModel::from_fns(
            states,
            actions,
            observations,
            discount,
            |a, s, s2| t[(a * ns + s) * ns + s2],
            |a, s2, o| z[(a * ns + s2) * no + o],
            |s, a| {
                sign * match &r[a * ns + s] {
                    RewardBlock::Const(c) => *c,
                    RewardBlock::Dense(d) => (0..ns)
                        .map(|s2| {
                            let tp = t[(a * ns + s) * ns + s2];
                            if tp == 0.0 {
                                return 0.0;
                            }
                            let e: f64 = (0..no)
                                .map(|o| z[(a * ns + s2) * no + o] * d[s2 * no + o])
                                .sum();
                            tp * e
                        })
                        .sum(),
                }
            },
            Some(start),
        )
        .map_err(|e| self.error(self.start.as_ref().map(|(_, l)| *l), e.to_string()))?;
        model.set_value_kind(kind);
        Ok(model)
    }
}

/// Reads a model in Cassandra's `.pomdp` format; `source_name` (a file name) prefixes error
/// messages: `tiger.pomdp:12: expected a probability, found 'x'`.
pub fn parse_pomdp(text: &str, source_name: &str) -> Result<PomdpModel, PomdpParseError> {
    let parser = Parser {
        source: source_name,
        toks: tokenize(text),
        pos: 0,
        discount: None,
        values: None,
        states: None,
        actions: None,
        observations: None,
        start: None,
        tables: None,
    };
    parser.parse()
}

fn is_mnemonic(name: &str) -> bool {
    let reserved = [
        "discount",
        "values",
        "states",
        "actions",
        "observations",
        "start",
        "include",
        "exclude",
        "uniform",
        "identity",
        "reset",
        "reward",
        "cost",
        "T",
        "O",
        "R",
    ];
    !name.is_empty()
        && !name.starts_with(|c: char| c.is_ascii_digit() || c == '+' || c == '-' || c == '.')
        && !name
            .chars()
            .any(|c| c.is_whitespace() || matches!(c, ':' | '#' | '*'))
        && !reserved.contains(&name)
}

/// Writes `model` in Cassandra's `.pomdp` format: names when every name is a valid mnemonic
/// (else counts), full matrices for `T` and `O`, and `R: a : s : * : * R(s, a)` (the file
/// holds the expected reward only). Numbers are written so that they read back exactly.
pub fn write_pomdp(model: &PomdpModel) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let sign = if model.value_kind() == ValueKind::Cost {
        -1.0
    } else {
        1.0
    };
    let list = |names: &[String]| {
        if names.iter().all(|n| is_mnemonic(n)) {
            names.join(" ")
        } else {
            names.len().to_string()
        }
    };
    let kind = match model.value_kind() {
        ValueKind::Reward => "reward",
        ValueKind::Cost => "cost",
    };
    let (ns, na) = (model.n_states(), model.n_actions());
    let _ = writeln!(out, "discount: {:?}", model.discount());
    let _ = writeln!(out, "values: {kind}");
    let _ = writeln!(out, "states: {}", list(model.state_names()));
    let _ = writeln!(out, "actions: {}", list(model.action_names()));
    let _ = writeln!(out, "observations: {}", list(model.observation_names()));
    let row = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:?}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let _ = writeln!(out, "start: {}", row(model.initial_belief()));
    for a in 0..na {
        let _ = writeln!(out, "T: {a}");
        for s in 0..ns {
            let _ = writeln!(out, "{}", row(model.transition_row(a, s)));
        }
    }
    for a in 0..na {
        let _ = writeln!(out, "O: {a}");
        for s2 in 0..ns {
            let _ = writeln!(out, "{}", row(model.observation_row(a, s2)));
        }
    }
    for a in 0..na {
        for s in 0..ns {
            let _ = writeln!(out, "R: {a} : {s} : * : * {:?}", sign * model.reward(s, a));
        }
    }
    out
}
