//! The experiment harness behind `ctbench`: YAML experiments ([`config`]), the run matrix
//! ([`matrix`]), stages and the runner ([`stages`], [`runner`]), measurement ([`measure`]),
//! checks before a run ([`validate`]), the output lock ([`lock`]), records ([`records`],
//! Parquet; [`recorder`], MCAP), figures ([`figures`], PNG), reports ([`report`], [`table1`],
//! [`margins_table`], [`peers_table`], and the HTML page [`html`]) and regression tracking ([`bench`], with the
//! benchmark history [`history`]). It drives the algorithms through their public APIs only.

pub mod bench;
pub mod config;
pub mod figures;
pub mod history;
pub mod html;
pub mod lock;
pub mod margins_table;
pub mod matrix;
pub mod measure;
pub mod numbers;
pub mod peers_table;
pub mod recorder;
pub mod records;
pub mod report;
pub mod robot_view;
pub mod runner;
pub mod stages;
pub mod table;
pub mod table1;
pub mod validate;
pub mod yardstick_table;
