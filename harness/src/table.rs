//! The harness's tables: named, equal-length, nullable columns, and their Parquet files.
//!
//! Every table the harness writes (`stages.parquet`, `trajectory.parquet`,
//! `reachability.parquet`, the benchmark history) is a few thousand rows of strings, integers,
//! floats and booleans, written once and read back only by the history and the tests. So the
//! files go through Apache Arrow's `parquet` crate directly (its column writers and its row
//! reader), without a data-frame engine: polars was 1,464 of the 2,750 unit-seconds of a cold
//! release build (`cargo build --timings`, 2026-12-20, AMD EPYC, 2 cores), for a table writer.
//! What is by hand here is only the mapping of these six column types to Parquet's.
//!
//! # The Parquet mapping
//!
//! Every column is `OPTIONAL` (a null is a missing value), in one row group, Snappy-compressed,
//! dictionary-encoded where that is smaller:
//!
//! | [`Values`] | Parquet physical type | logical type | pyarrow reads |
//! |---|---|---|---|
//! | `Str` | `BYTE_ARRAY` | `STRING` | `string` |
//! | `F64` | `DOUBLE` | - | `double` |
//! | `U64` | `INT64` | `INTEGER(64, unsigned)` | `uint64` |
//! | `U32` | `INT32` | `INTEGER(32, unsigned)` | `uint32` |
//! | `I64` | `INT64` | `INTEGER(64, signed)` | `int64` |
//! | `Bool` | `BOOLEAN` | - | `bool` |
//!
//! Files from other writers read back by the same mapping (an older history written by polars,
//! say); a codec other than Snappy or none is an error that names the file.

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use parquet::basic::{Compression, ConvertedType, LogicalType, Repetition, Type as PhysicalType};
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int32Type, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::record::Field;
use parquet::schema::types::{ColumnDescriptor, Type};

/// One column's values; `None` is null.
#[derive(Clone, Debug, PartialEq)]
pub enum Values {
    Str(Vec<Option<String>>),
    F64(Vec<Option<f64>>),
    U64(Vec<Option<u64>>),
    U32(Vec<Option<u32>>),
    I64(Vec<Option<i64>>),
    Bool(Vec<Option<bool>>),
}

/// The type of a column, without its values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColumnType {
    Str,
    F64,
    U64,
    U32,
    I64,
    Bool,
}

macro_rules! values_from {
    ($t:ty, $variant:ident) => {
        impl From<Vec<$t>> for Values {
            fn from(v: Vec<$t>) -> Values {
                Values::$variant(v.into_iter().map(Some).collect())
            }
        }
        impl From<Vec<Option<$t>>> for Values {
            fn from(v: Vec<Option<$t>>) -> Values {
                Values::$variant(v)
            }
        }
    };
}
values_from!(String, Str);
values_from!(f64, F64);
values_from!(u64, U64);
values_from!(u32, U32);
values_from!(i64, I64);
values_from!(bool, Bool);

impl Values {
    pub fn len(&self) -> usize {
        match self {
            Values::Str(v) => v.len(),
            Values::F64(v) => v.len(),
            Values::U64(v) => v.len(),
            Values::U32(v) => v.len(),
            Values::I64(v) => v.len(),
            Values::Bool(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn kind(&self) -> ColumnType {
        match self {
            Values::Str(_) => ColumnType::Str,
            Values::F64(_) => ColumnType::F64,
            Values::U64(_) => ColumnType::U64,
            Values::U32(_) => ColumnType::U32,
            Values::I64(_) => ColumnType::I64,
            Values::Bool(_) => ColumnType::Bool,
        }
    }

    /// `n` nulls of a kind.
    pub fn nulls(kind: ColumnType, n: usize) -> Values {
        match kind {
            ColumnType::Str => Values::Str(vec![None; n]),
            ColumnType::F64 => Values::F64(vec![None; n]),
            ColumnType::U64 => Values::U64(vec![None; n]),
            ColumnType::U32 => Values::U32(vec![None; n]),
            ColumnType::I64 => Values::I64(vec![None; n]),
            ColumnType::Bool => Values::Bool(vec![None; n]),
        }
    }

    /// The numeric values as floats (`None` for nulls; `None` overall for strings).
    pub fn to_f64(&self) -> Option<Vec<Option<f64>>> {
        Some(match self {
            Values::F64(v) => v.clone(),
            Values::U64(v) => v.iter().map(|x| x.map(|x| x as f64)).collect(),
            Values::U32(v) => v.iter().map(|x| x.map(f64::from)).collect(),
            Values::I64(v) => v.iter().map(|x| x.map(|x| x as f64)).collect(),
            Values::Bool(v) => v
                .iter()
                .map(|x| x.map(|b| f64::from(u8::from(b))))
                .collect(),
            Values::Str(_) => return None,
        })
    }

    /// Every value as text (numbers as Rust prints them).
    pub fn to_strings(&self) -> Vec<Option<String>> {
        fn text<T: ToString>(v: &[Option<T>]) -> Vec<Option<String>> {
            v.iter().map(|x| x.as_ref().map(T::to_string)).collect()
        }
        match self {
            Values::Str(v) => v.clone(),
            Values::F64(v) => text(v),
            Values::U64(v) => text(v),
            Values::U32(v) => text(v),
            Values::I64(v) => text(v),
            Values::Bool(v) => text(v),
        }
    }

    /// The values converted to `kind`: numbers widen to float64, anything becomes a string;
    /// other conversions are errors.
    pub fn cast(&self, kind: ColumnType) -> Result<Values> {
        Ok(match kind {
            k if k == self.kind() => self.clone(),
            ColumnType::Str => Values::Str(self.to_strings()),
            ColumnType::F64 => match self.to_f64() {
                Some(v) => Values::F64(v),
                None => bail!("a {:?} column cannot become {kind:?}", self.kind()),
            },
            _ => bail!("a {:?} column cannot become {kind:?}", self.kind()),
        })
    }

    /// The rows where `keep` is true.
    pub fn filter(&self, keep: &[bool]) -> Values {
        fn pick<T: Clone>(v: &[Option<T>], keep: &[bool]) -> Vec<Option<T>> {
            v.iter()
                .zip(keep)
                .filter(|(_, &k)| k)
                .map(|(x, _)| x.clone())
                .collect()
        }
        match self {
            Values::Str(v) => Values::Str(pick(v, keep)),
            Values::F64(v) => Values::F64(pick(v, keep)),
            Values::U64(v) => Values::U64(pick(v, keep)),
            Values::U32(v) => Values::U32(pick(v, keep)),
            Values::I64(v) => Values::I64(pick(v, keep)),
            Values::Bool(v) => Values::Bool(pick(v, keep)),
        }
    }

    /// `self` followed by `other`, which must be of the same kind.
    pub fn append(&mut self, other: &Values) -> Result<()> {
        match (self, other) {
            (Values::Str(a), Values::Str(b)) => a.extend_from_slice(b),
            (Values::F64(a), Values::F64(b)) => a.extend_from_slice(b),
            (Values::U64(a), Values::U64(b)) => a.extend_from_slice(b),
            (Values::U32(a), Values::U32(b)) => a.extend_from_slice(b),
            (Values::I64(a), Values::I64(b)) => a.extend_from_slice(b),
            (Values::Bool(a), Values::Bool(b)) => a.extend_from_slice(b),
            (a, b) => bail!("appending a {:?} column to a {:?} one", b.kind(), a.kind()),
        }
        Ok(())
    }
}

/// A named column.
#[derive(Clone, Debug, PartialEq)]
pub struct Column {
    pub name: String,
    pub values: Values,
}

impl Column {
    pub fn new(name: impl Into<String>, values: impl Into<Values>) -> Column {
        Column {
            name: name.into(),
            values: values.into(),
        }
    }
}

/// Equal-length columns with distinct names.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    columns: Vec<Column>,
    height: usize,
}

impl Table {
    pub fn new(columns: Vec<Column>) -> Result<Table> {
        let height = columns.first().map_or(0, |c| c.values.len());
        for (i, c) in columns.iter().enumerate() {
            if c.values.len() != height {
                bail!(
                    "column {} has {} rows, column {} has {height}",
                    c.name,
                    c.values.len(),
                    columns[0].name
                );
            }
            if columns[..i].iter().any(|d| d.name == c.name) {
                bail!("two columns are named {}", c.name);
            }
        }
        Ok(Table { columns, height })
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn columns(&self) -> &[Column] {
        &self.columns
    }

    pub fn column(&self, name: &str) -> Option<&Values> {
        self.columns
            .iter()
            .find(|c| c.name == name)
            .map(|c| &c.values)
    }

    /// The rows where `keep` is true.
    pub fn filter(&self, keep: &[bool]) -> Table {
        let columns = self
            .columns
            .iter()
            .map(|c| Column {
                name: c.name.clone(),
                values: c.values.filter(keep),
            })
            .collect();
        Table {
            columns,
            height: keep.iter().filter(|&&k| k).count(),
        }
    }
}

/// Writes equal-length columns to a Parquet file ([`write_parquet`]).
pub fn write_columns(columns: Vec<Column>, path: &Path) -> Result<()> {
    let table = Table::new(columns).with_context(|| format!("building {}", path.display()))?;
    write_parquet(&table, path)
}

/// Writes a table to a Parquet file, through a temporary file and a rename so that a reader
/// never sees half a file.
pub fn write_parquet(table: &Table, path: &Path) -> Result<()> {
    let tmp = path.with_extension("parquet.tmp");
    let file = File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    write_to(table, file).with_context(|| format!("writing Parquet to {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))
}

fn write_to(table: &Table, file: File) -> Result<()> {
    let fields = table
        .columns
        .iter()
        .map(|c| parquet_field(&c.name, c.values.kind()).map(Arc::new))
        .collect::<Result<Vec<_>>>()?;
    let schema = Type::group_type_builder("schema")
        .with_fields(fields)
        .build()?;
    let properties = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_created_by(format!("ctbench {}", env!("CARGO_PKG_VERSION")))
        .build();
    let mut writer = SerializedFileWriter::new(file, Arc::new(schema), Arc::new(properties))?;
    let mut row_group = writer.next_row_group()?;
    for c in &table.columns {
        let mut column = row_group
            .next_column()?
            .context("the writer has fewer columns than its schema")?;
        match &c.values {
            Values::Str(v) => {
                write_column::<ByteArrayType, _>(&mut column, v, |s| ByteArray::from(s.as_str()))?
            }
            Values::F64(v) => write_column::<DoubleType, _>(&mut column, v, |&x| x)?,
            // Parquet keeps unsigned integers in the signed physical types, bit for bit.
            Values::U64(v) => write_column::<Int64Type, _>(&mut column, v, |&x| x as i64)?,
            Values::U32(v) => write_column::<Int32Type, _>(&mut column, v, |&x| x as i32)?,
            Values::I64(v) => write_column::<Int64Type, _>(&mut column, v, |&x| x)?,
            Values::Bool(v) => write_column::<BoolType, _>(&mut column, v, |&x| x)?,
        }
        column.close()?;
    }
    row_group.close()?;
    writer.close()?;
    Ok(())
}

fn parquet_field(name: &str, kind: ColumnType) -> Result<Type> {
    let (physical, logical) = match kind {
        ColumnType::Str => (PhysicalType::BYTE_ARRAY, Some(LogicalType::String)),
        ColumnType::F64 => (PhysicalType::DOUBLE, None),
        ColumnType::U64 => (PhysicalType::INT64, Some(LogicalType::integer(64, false))),
        ColumnType::U32 => (PhysicalType::INT32, Some(LogicalType::integer(32, false))),
        ColumnType::I64 => (PhysicalType::INT64, Some(LogicalType::integer(64, true))),
        ColumnType::Bool => (PhysicalType::BOOLEAN, None),
    };
    Ok(Type::primitive_type_builder(name, physical)
        .with_repetition(Repetition::OPTIONAL)
        .with_logical_type(logical)
        .build()?)
}

/// One optional column: the present values, and a definition level per row (1 present, 0
/// null).
fn write_column<T: parquet::data_type::DataType, V>(
    column: &mut parquet::file::writer::SerializedColumnWriter<'_>,
    values: &[Option<V>],
    to_parquet: impl Fn(&V) -> T::T,
) -> Result<()> {
    let present: Vec<T::T> = values.iter().flatten().map(to_parquet).collect();
    let levels: Vec<i16> = values.iter().map(|v| i16::from(v.is_some())).collect();
    column
        .typed::<T>()
        .write_batch(&present, Some(&levels), None)?;
    Ok(())
}

/// Reads a Parquet file of flat columns of the six kinds.
pub fn read_parquet(path: &Path) -> Result<Table> {
    read_from(path).with_context(|| format!("reading {}", path.display()))
}

fn read_from(path: &Path) -> Result<Table> {
    let reader = SerializedFileReader::try_from(path)?;
    let descriptors = reader
        .metadata()
        .file_metadata()
        .schema_descr()
        .columns()
        .to_vec();
    let mut columns = descriptors
        .iter()
        .map(|d| Ok(Column::new(d.name(), Values::nulls(column_kind(d)?, 0))))
        .collect::<Result<Vec<_>>>()?;
    for row in reader.get_row_iter(None)? {
        let row = row?;
        for (column, (_, field)) in columns.iter_mut().zip(row.get_column_iter()) {
            push(&mut column.values, field).with_context(|| format!("column {}", column.name))?;
        }
    }
    Table::new(columns)
}

/// The kind a Parquet column reads as.
fn column_kind(d: &ColumnDescriptor) -> Result<ColumnType> {
    let unsigned = matches!(d.logical_type_ref(), Some(LogicalType::Integer(t)) if !t.is_signed)
        || matches!(
            d.converted_type(),
            ConvertedType::UINT_32 | ConvertedType::UINT_64
        );
    Ok(match d.physical_type() {
        PhysicalType::BYTE_ARRAY => ColumnType::Str,
        PhysicalType::DOUBLE | PhysicalType::FLOAT => ColumnType::F64,
        PhysicalType::INT64 if unsigned => ColumnType::U64,
        PhysicalType::INT32 if unsigned => ColumnType::U32,
        PhysicalType::INT64 | PhysicalType::INT32 => ColumnType::I64,
        PhysicalType::BOOLEAN => ColumnType::Bool,
        other => bail!("column {}: Parquet type {other} is not read here", d.name()),
    })
}

fn push(values: &mut Values, field: &Field) -> Result<()> {
    match (values, field) {
        (Values::Str(v), Field::Null) => v.push(None),
        (Values::F64(v), Field::Null) => v.push(None),
        (Values::U64(v), Field::Null) => v.push(None),
        (Values::U32(v), Field::Null) => v.push(None),
        (Values::I64(v), Field::Null) => v.push(None),
        (Values::Bool(v), Field::Null) => v.push(None),
        (Values::Str(v), Field::Str(s)) => v.push(Some(s.clone())),
        (Values::F64(v), Field::Double(x)) => v.push(Some(*x)),
        (Values::F64(v), Field::Float(x)) => v.push(Some(f64::from(*x))),
        (Values::U64(v), Field::ULong(x)) => v.push(Some(*x)),
        (Values::U32(v), Field::UInt(x)) => v.push(Some(*x)),
        (Values::I64(v), Field::Long(x)) => v.push(Some(*x)),
        (Values::I64(v), Field::Int(x)) => v.push(Some(i64::from(*x))),
        (Values::Bool(v), Field::Bool(x)) => v.push(Some(*x)),
        (v, field) => bail!("a {field:?} in a {:?} column", v.kind()),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Table {
        Table::new(vec![
            Column::new("s", vec![Some("a".to_string()), None, Some("c".into())]),
            Column::new("f", vec![1.5, -0.0, f64::MAX]),
            Column::new("u", vec![Some(u64::MAX), None, Some(0)]),
            Column::new("n", vec![7u32, 0, u32::MAX]),
            Column::new("i", vec![Some(i64::MIN), Some(-1), None]),
            Column::new("b", vec![Some(true), None, Some(false)]),
        ])
        .unwrap()
    }

    #[test]
    fn every_kind_and_null_reads_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.parquet");
        write_parquet(&sample(), &path).unwrap();
        assert_eq!(read_parquet(&path).unwrap(), sample());
        assert!(!path.with_extension("parquet.tmp").exists());
    }

    #[test]
    fn an_empty_table_keeps_its_schema() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.parquet");
        let empty = sample().filter(&[false; 3]);
        write_parquet(&empty, &path).unwrap();
        let back = read_parquet(&path).unwrap();
        assert_eq!(back.height(), 0);
        assert_eq!(back.column("u"), Some(&Values::U64(vec![])));
    }

    #[test]
    fn ragged_or_twice_named_columns_are_refused() {
        let ragged = Table::new(vec![
            Column::new("a", vec![1.0]),
            Column::new("b", vec![1.0, 2.0]),
        ]);
        assert!(ragged
            .unwrap_err()
            .to_string()
            .contains("column b has 2 rows"));
        let twice = Table::new(vec![
            Column::new("a", vec![1.0]),
            Column::new("a", vec![2.0]),
        ]);
        assert!(twice
            .unwrap_err()
            .to_string()
            .contains("two columns are named a"));
    }

    #[test]
    fn casts_widen_numbers_and_print_strings() {
        let u = Values::from(vec![Some(3u64), None]);
        assert_eq!(
            u.cast(ColumnType::F64).unwrap(),
            Values::F64(vec![Some(3.0), None])
        );
        assert_eq!(
            u.cast(ColumnType::Str).unwrap(),
            Values::Str(vec![Some("3".into()), None])
        );
        assert!(Values::from(vec!["x".to_string()])
            .cast(ColumnType::F64)
            .is_err());
    }
}
