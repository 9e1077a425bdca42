//! Parameters declared once: [`param_table!`] turns one line per scenario
//! parameter (name, type, default, allowed range, unit, source, meaning) into
//! the serde struct of its table, the table's `Default`, its range checks
//! ([`Table::check`]) and its rows of the README's parameter tables
//! ([`Table::sections`], [`markdown`]).
//!
//! A line reads
//!
//! ```text
//! v_max: f32 = 10.0, real(>= 0.0, < 1e6), "length / time", choice, "Speed limit; 0 disables it";
//! ```
//!
//! The range is one of `real(OP lo, OP hi)` (`>`/`>=` and `<`/`<=`: open or
//! closed ends; `f32` values), `int(lo, hi)` (closed; whole numbers), `zero_or(...)`
//! (0, or a `real` range), `code("text")` (checked by code beside the table,
//! the text documents it) or `any`. A range applies to every element of an
//! array, list or option. A bound may name another field of the same table
//! through the binding the table declares (`pub struct ThreatParams [t]`:
//! `real(> t.d, < 1e6)`). A nested table is `name: Type = default, table, "doc";`
//! (`table(paper: a, b)` where the nesting table's defaults of `a` and `b` come
//! from the paper), `groups` (rows shown, checked by code) or `hidden`.
//!
//! A parameter that the kernels read as it is (an `f32`, `u32` or `bool`, see
//! [`KernelValue`]) ends its line `=> kernel` (or `=> kernel as NAME` where the
//! kernels call it otherwise): the table, declared `pub struct DefenseParams [d]
//! kernel(defense_kernel)`, then also generates the macro `defense_kernel!`
//! listing those parameters (name in the kernels, type, field, meaning), from
//! which `GpuParams` (src/kernel/params.rs) declares each one's field, Rust and
//! WGSL, and copies its value. A line marked so in a table without `kernel(...)`
//! does not compile.

mod text;
pub use text::{bound_text, markdown, real_text, short, show_default};

/// Where a parameter's default comes from (the README's `source` column).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// The paper states it.
    Paper,
    /// The paper is silent or ambiguous: a choice, documented in docs/model.md.
    Choice,
    /// A switch between readings or features; the default is the paper's where it has one.
    Option,
    /// A mechanism beyond the paper (an extension of the model).
    Extension,
}

impl Source {
    /// The word of the README's `source` column.
    pub fn as_str(self) -> &'static str {
        match self {
            Source::Paper => "paper",
            Source::Choice => "choice",
            Source::Option => "option",
            Source::Extension => "extension",
        }
    }
}

/// Lower end of an allowed interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Lo {
    /// Excluded.
    Open(f32),
    /// Included.
    Closed(f32),
}

/// Upper end of an allowed interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Hi {
    /// Excluded.
    Open(f32),
    /// Included.
    Closed(f32),
}

impl Lo {
    /// The interval's opening bracket and the bound: `(` excluded, `[` included.
    fn bracket(self) -> (&'static str, f32) {
        match self {
            Lo::Open(a) => ("(", a),
            Lo::Closed(a) => ("[", a),
        }
    }
}

impl Hi {
    /// The bound and the interval's closing bracket: `)` excluded, `]` included.
    fn bracket(self) -> (&'static str, f32) {
        match self {
            Hi::Open(b) => (")", b),
            Hi::Closed(b) => ("]", b),
        }
    }
}

/// A value outside its allowed range; the scenario layer adds the file (or flag).
#[derive(Clone, Debug, PartialEq)]
pub struct Violation {
    /// The key, with indices: `defense.counts[1]`.
    pub key: String,
    /// The value as written back.
    pub value: String,
    /// The allowed range in words.
    pub allowed: String,
}

/// The outcome of a range check.
pub type Checked = Result<(), Violation>;

/// Checks a finite `v` against `lo` and `hi`.
pub fn check_real(key: &str, v: f32, lo: Lo, hi: Hi) -> Checked {
    let ok_lo = match lo {
        Lo::Open(a) => v > a,
        Lo::Closed(a) => v >= a,
    };
    let ok_hi = match hi {
        Hi::Open(b) => v < b,
        Hi::Closed(b) => v <= b,
    };
    if v.is_finite() && ok_lo && ok_hi {
        return Ok(());
    }
    let ((l, a), (h, b)) = (lo.bracket(), hi.bracket());
    Err(Violation { key: key.into(), value: v.to_string(), allowed: format!("a finite number in {l}{a}, {b}{h}") })
}

/// Checks a whole number `v` against the closed interval `[lo, hi]`.
pub fn check_int(key: &str, v: f64, lo: f64, hi: f64) -> Checked {
    if v >= lo && v <= hi {
        return Ok(());
    }
    Err(Violation { key: key.into(), value: v.to_string(), allowed: format!("an integer in [{lo}, {hi}]") })
}

/// Real values checked element by element: an `f32`, or an array, list or option of them.
pub trait Reals {
    /// Calls `f` with each value and its key (`key[i]` for an element).
    fn each_real(&self, key: &str, f: &mut dyn FnMut(&str, f32) -> Checked) -> Checked;
}

impl Reals for f32 {
    fn each_real(&self, key: &str, f: &mut dyn FnMut(&str, f32) -> Checked) -> Checked {
        f(key, *self)
    }
}

impl<T: Reals, const N: usize> Reals for [T; N] {
    fn each_real(&self, key: &str, f: &mut dyn FnMut(&str, f32) -> Checked) -> Checked {
        self.as_slice().each_real(key, f)
    }
}

impl<T: Reals> Reals for [T] {
    fn each_real(&self, key: &str, f: &mut dyn FnMut(&str, f32) -> Checked) -> Checked {
        self.iter().enumerate().try_for_each(|(i, v)| v.each_real(&format!("{key}[{i}]"), f))
    }
}

impl<T: Reals> Reals for Vec<T> {
    fn each_real(&self, key: &str, f: &mut dyn FnMut(&str, f32) -> Checked) -> Checked {
        self.as_slice().each_real(key, f)
    }
}

impl<T: Reals> Reals for Option<T> {
    fn each_real(&self, key: &str, f: &mut dyn FnMut(&str, f32) -> Checked) -> Checked {
        self.as_ref().map_or(Ok(()), |v| v.each_real(key, f))
    }
}

/// Whole numbers checked element by element: a `u32` or `u64`, or an array or list of them.
pub trait Ints {
    /// Calls `f` with each value (as `f64`, exact below 2^53) and its key.
    fn each_int(&self, key: &str, f: &mut dyn FnMut(&str, f64) -> Checked) -> Checked;
}

impl Ints for u32 {
    fn each_int(&self, key: &str, f: &mut dyn FnMut(&str, f64) -> Checked) -> Checked {
        f(key, *self as f64)
    }
}

impl Ints for u64 {
    fn each_int(&self, key: &str, f: &mut dyn FnMut(&str, f64) -> Checked) -> Checked {
        f(key, *self as f64)
    }
}

impl<T: Ints, const N: usize> Ints for [T; N] {
    fn each_int(&self, key: &str, f: &mut dyn FnMut(&str, f64) -> Checked) -> Checked {
        self.iter().enumerate().try_for_each(|(i, v)| v.each_int(&format!("{key}[{i}]"), f))
    }
}

impl<T: Ints> Ints for Vec<T> {
    fn each_int(&self, key: &str, f: &mut dyn FnMut(&str, f64) -> Checked) -> Checked {
        self.iter().enumerate().try_for_each(|(i, v)| v.each_int(&format!("{key}[{i}]"), f))
    }
}

/// The type of a parameter the kernels read as it is (a line ending `=> kernel`)
/// and its value there: an `f32` or `u32` itself, a `bool` as 0 or 1.
pub trait KernelValue: Copy {
    /// The type of its field of `GpuParams`.
    type Gpu;
    /// The value the kernels read.
    fn gpu(self) -> Self::Gpu;
}

impl KernelValue for f32 {
    type Gpu = f32;
    fn gpu(self) -> f32 {
        self
    }
}

impl KernelValue for u32 {
    type Gpu = u32;
    fn gpu(self) -> u32 {
        self
    }
}

impl KernelValue for bool {
    type Gpu = u32;
    fn gpu(self) -> u32 {
        self as u32
    }
}

/// One row of a parameter table.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// The full key (`defense.counts`).
    pub key: String,
    /// The default, as TOML shows it (`[12, 52, 62]`, `"own"`), or `absent`.
    pub default: String,
    /// The allowed range (of each element), or empty.
    pub range: String,
    /// The unit, or empty.
    pub unit: &'static str,
    /// Where the default comes from.
    pub source: Source,
    /// What the parameter means.
    pub meaning: &'static str,
}

/// The rows of one table (`defense`; the top level is the empty name).
#[derive(Clone, Debug, PartialEq)]
pub struct Section {
    /// The table's key prefix.
    pub table: String,
    /// Its parameters, in declaration order.
    pub rows: Vec<Row>,
}

/// A table declared with [`param_table!`].
pub trait Table {
    /// Checks every declared range of this table and of its nested tables
    /// (keys under `prefix`); the first value out of range is the error.
    fn check(&self, prefix: &str) -> Checked;
    /// Appends this table's section, then each nested table's, with defaults
    /// read from `self`.
    fn sections(&self, prefix: &str, out: &mut Vec<Section>);
}

/// `prefix.name`, or `name` at the top level.
pub fn join(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_string()
    } else {
        format!("{prefix}.{name}")
    }
}

/// Declares a table of scenario parameters once (see the module's docs).
macro_rules! param_table {
    (
        $(#[$sattr:meta])*
        pub struct $name:ident [$me:ident] $( kernel($kmacro:ident) )? {
            $(
                $(#[$fattr:meta])*
                $field:ident : $ty:ty = $default:expr,
                    $kind:ident $( ( $($karg:tt)* ) )?, $first:literal $(, $source:ident, $meaning:literal)?
                    $( => $kflag:ident $( as $kname:ident )? )?;
            )*
        }
    ) => {
        $crate::params::decl::param_table!(
            @kernel_list ($) [$($kmacro)?] []
            $( { $field : $ty ; $($meaning)? ; $( $kflag $($kname)? )? } )*
        );

        $(#[$sattr])*
        pub struct $name {
            $(
                #[doc = $crate::params::decl::param_table!(@doc $first $(, $source, $meaning)?)]
                #[doc = ""]
                #[doc = concat!("Default: `", stringify!($default), "`.")]
                $(#[$fattr])*
                pub $field: $ty,
            )*
        }

        impl Default for $name {
            fn default() -> Self {
                Self { $($field: $default,)* }
            }
        }

        impl $crate::params::decl::Table for $name {
            fn check(&self, prefix: &str) -> $crate::params::decl::Checked {
                let $me = self;
                let _ = (&$me, prefix);
                $(
                    $crate::params::decl::param_table!(@check $me, prefix, $field, $kind $( ( $($karg)* ) )?);
                )*
                Ok(())
            }

            fn sections(&self, prefix: &str, out: &mut Vec<$crate::params::decl::Section>) {
                let $me = self;
                let _ = &$me;
                let at = out.len();
                out.push($crate::params::decl::Section { table: prefix.to_string(), rows: Vec::new() });
                $(
                    $crate::params::decl::param_table!(
                        @rows $me, prefix, out, at, $field, $first $(, $source, $meaning)?; $kind $( ( $($karg)* ) )?
                    );
                )*
                if out[at].rows.is_empty() {
                    out.remove(at);
                }
            }
        }
    };

    // The kernel parameters' list, one line at a time; at the end, the macro
    // `$kmacro! { mount; next! { args } lists }` that calls
    // `next! { args lists [mount: list] }`, so that the lists of several
    // tables chain (src/kernel/params.rs).
    (@kernel_list ($d:tt) [] [$($acc:tt)*]) => {};
    (@kernel_list ($d:tt) [$kmacro:ident] [$($acc:tt)*]) => {
        /// The kernel parameters of this table (lines ending `=> kernel`), for `GpuParams`.
        macro_rules! $kmacro {
            ($d mount:ident; $d next:ident ! { $d ($d args:tt)* } $d ($d lists:tt)*) => {
                $d next! { $d ($d args)* $d ($d lists)* [$d mount: $($acc)*] }
            };
        }
        pub(crate) use $kmacro;
    };
    (@kernel_list ($d:tt) [$($kmacro:ident)?] [$($acc:tt)*]
        { $field:ident : $ty:ty ; $meaning:literal ; kernel $kname:ident } $($rest:tt)*) => {
        $crate::params::decl::param_table!(@kernel_table $field $($kmacro)?);
        $crate::params::decl::param_table!(
            @kernel_list ($d) [$($kmacro)?] [$($acc)* $kname: $ty = $field, $meaning;] $($rest)*
        );
    };
    (@kernel_list ($d:tt) [$($kmacro:ident)?] [$($acc:tt)*]
        { $field:ident : $ty:ty ; $meaning:literal ; kernel } $($rest:tt)*) => {
        $crate::params::decl::param_table!(@kernel_table $field $($kmacro)?);
        $crate::params::decl::param_table!(
            @kernel_list ($d) [$($kmacro)?] [$($acc)* $field: $ty = $field, $meaning;] $($rest)*
        );
    };
    (@kernel_list ($d:tt) [$($kmacro:ident)?] [$($acc:tt)*] { $field:ident : $ty:ty ; $($meaning:literal)? ; $($flag:tt)+ } $($rest:tt)*) => {
        compile_error!(concat!(
            "parameter `", stringify!($field), "`: a kernel parameter's line (with unit, source and meaning) ends \
             `=> kernel` or `=> kernel as NAME`"
        ));
    };
    (@kernel_list ($d:tt) [$($kmacro:ident)?] [$($acc:tt)*] { $($line:tt)* } $($rest:tt)*) => {
        $crate::params::decl::param_table!(@kernel_list ($d) [$($kmacro)?] [$($acc)*] $($rest)*);
    };
    (@kernel_table $field:ident $kmacro:ident) => {};
    (@kernel_table $field:ident) => {
        compile_error!(concat!(
            "parameter `", stringify!($field), "` ends `=> kernel` in a table without `kernel(NAME)` after its binding"
        ));
    };

    (@doc $unit:literal, $source:ident, $meaning:literal) => {
        concat!($meaning, " (", $unit, "; ", stringify!($source), ").")
    };
    (@doc $doc:literal) => {
        concat!($doc, ".")
    };

    (@lo >= $v:expr) => { $crate::params::decl::Lo::Closed($v) };
    (@lo > $v:expr) => { $crate::params::decl::Lo::Open($v) };
    (@hi <= $v:expr) => { $crate::params::decl::Hi::Closed($v) };
    (@hi < $v:expr) => { $crate::params::decl::Hi::Open($v) };

    (@source paper) => { $crate::params::decl::Source::Paper };
    (@source choice) => { $crate::params::decl::Source::Choice };
    (@source option) => { $crate::params::decl::Source::Option };
    (@source extension) => { $crate::params::decl::Source::Extension };

    (@check $me:ident, $prefix:ident, $field:ident, real($lop:tt $lo:expr, $hop:tt $hi:expr)) => {
        $crate::params::decl::Reals::each_real(
            &$me.$field,
            &$crate::params::decl::join($prefix, stringify!($field)),
            &mut |k, v| $crate::params::decl::check_real(
                k, v, $crate::params::decl::param_table!(@lo $lop $lo), $crate::params::decl::param_table!(@hi $hop $hi)
            ),
        )?
    };
    (@check $me:ident, $prefix:ident, $field:ident, zero_or($lop:tt $lo:expr, $hop:tt $hi:expr)) => {
        $crate::params::decl::Reals::each_real(
            &$me.$field,
            &$crate::params::decl::join($prefix, stringify!($field)),
            &mut |k, v| if v == 0.0 { Ok(()) } else { $crate::params::decl::check_real(
                k, v, $crate::params::decl::param_table!(@lo $lop $lo), $crate::params::decl::param_table!(@hi $hop $hi)
            ) },
        )?
    };
    (@check $me:ident, $prefix:ident, $field:ident, int($lo:expr, $hi:expr)) => {
        $crate::params::decl::Ints::each_int(
            &$me.$field,
            &$crate::params::decl::join($prefix, stringify!($field)),
            &mut |k, v| $crate::params::decl::check_int(k, v, ($lo) as f64, ($hi) as f64),
        )?
    };
    (@check $me:ident, $prefix:ident, $field:ident, table $( ( $($x:tt)* ) )?) => {
        $crate::params::decl::Table::check(&$me.$field, &$crate::params::decl::join($prefix, stringify!($field)))?
    };
    (@check $me:ident, $prefix:ident, $field:ident, $other:ident $( ( $($x:tt)* ) )?) => {};

    (@range $me:ident, real($lop:tt $lo:expr, $hop:tt $hi:expr)) => {
        $crate::params::decl::real_text(
            $crate::params::decl::param_table!(@lo $lop $lo), stringify!($lo),
            $crate::params::decl::param_table!(@hi $hop $hi), stringify!($hi),
        )
    };
    (@range $me:ident, zero_or($lop:tt $lo:expr, $hop:tt $hi:expr)) => {
        format!("0, or {}", $crate::params::decl::param_table!(@range $me, real($lop $lo, $hop $hi)))
    };
    (@range $me:ident, int($lo:expr, $hi:expr)) => {
        format!(
            "[{}, {}]",
            $crate::params::decl::bound_text(stringify!($lo), ($lo) as f64),
            $crate::params::decl::bound_text(stringify!($hi), ($hi) as f64),
        )
    };
    (@range $me:ident, code($text:literal)) => { String::from($text) };
    (@range $me:ident, any) => { String::new() };

    (@rows $me:ident, $prefix:ident, $out:ident, $at:ident, $field:ident, $doc:literal; table) => {
        $crate::params::decl::Table::sections(&$me.$field, &$crate::params::decl::join($prefix, stringify!($field)), $out)
    };
    (@rows $me:ident, $prefix:ident, $out:ident, $at:ident, $field:ident, $doc:literal; groups) => {
        $crate::params::decl::Table::sections(&$me.$field, &$crate::params::decl::join($prefix, stringify!($field)), $out)
    };
    (@rows $me:ident, $prefix:ident, $out:ident, $at:ident, $field:ident, $doc:literal; hidden) => {};
    (@rows $me:ident, $prefix:ident, $out:ident, $at:ident, $field:ident, $doc:literal; table(paper: $($pf:ident),*)) => {{
        let from = $out.len();
        $crate::params::decl::Table::sections(&$me.$field, &$crate::params::decl::join($prefix, stringify!($field)), $out);
        for s in &mut $out[from..] {
            for r in &mut s.rows {
                if [$(stringify!($pf)),*].contains(&r.key.rsplit('.').next().unwrap_or("")) {
                    r.source = $crate::params::decl::Source::Paper;
                }
            }
        }
    }};
    (@rows $me:ident, $prefix:ident, $out:ident, $at:ident, $field:ident, $unit:literal, $source:ident, $meaning:literal;
        $kind:ident $( ( $($karg:tt)* ) )?) => {
        $out[$at].rows.push($crate::params::decl::Row {
            key: $crate::params::decl::join($prefix, stringify!($field)),
            default: $crate::params::decl::show_default(&$me.$field),
            range: $crate::params::decl::param_table!(@range $me, $kind $( ( $($karg)* ) )?),
            unit: $unit,
            source: $crate::params::decl::param_table!(@source $source),
            meaning: $meaning,
        })
    };
}
pub(crate) use param_table;
