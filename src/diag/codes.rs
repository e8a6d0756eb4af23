//! The one registry of diagnostic codes. Every error and warning the front
//! end can report is listed here with its stable id, its severity and the
//! long description `qsd explain CODE` prints.

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    Error,
    Warning,
}

macro_rules! codes {
    ($($variant:ident = $id:literal, $sev:ident, $title:literal, $long:literal;)*) => {
        /// A diagnostic code. `Code::id()` is the stable string users see.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum Code { $($variant,)* }

        impl Code {
            /// Every code, in registry order.
            pub const ALL: &'static [Code] = &[$(Code::$variant,)*];
            pub fn id(self) -> &'static str { match self { $(Code::$variant => $id,)* } }
            pub fn severity(self) -> Severity { match self { $(Code::$variant => Severity::$sev,)* } }
            /// One line: what the code is about.
            pub fn title(self) -> &'static str { match self { $(Code::$variant => $title,)* } }
            /// The long description for `qsd explain`.
            pub fn explanation(self) -> &'static str { match self { $(Code::$variant => $long,)* } }
        }
    };
}

codes! {
    Syntax = "bd::syntax", Error, "the spec does not parse",
        "The parser met something it did not expect. The report lists what would have been \
         valid at that point. Items are `env`, `streams { }`, `const`, `let` and `bd`; keywords \
         (`in`, `where`, `scale`, ...) cannot be used as names.";
    TooDeep = "bd::too-deep", Error, "the spec nests too deeply",
        "Expressions may nest at most 256 levels. Every open bracket counts one level, and so \
         does every operator and `if` inside the innermost bracket: a chain `a + b + c` or \
         `- - x` builds a tree as deep as it is long (a `,` starts a new count). Deeper \
         nesting is refused before parsing so that no input can exhaust the stack. Split the \
         expression with `let`.";
    InvalidUtf8 = "bd::invalid-utf8", Error, "the file is not UTF-8",
        "A `.bd` file must be UTF-8 text. The report points at the first invalid byte.";
    NoSchema = "bd::no-schema", Error, "the spec declares no streams",
        "A spec must say what a trajectory carries: either `env NAME` (a built-in schema: \
         see `qsd envs`) or a `streams { name: type ... }` block — exactly one of them.";
    UnknownEnv = "bd::unknown-env", Error, "no built-in schema has this name",
        "`env NAME` imports a built-in schema. The known names are listed in the help; \
         declare your own with `streams { ... }` for any other source.";
    InvalidStream = "bd::invalid-stream", Error, "a stream declaration is malformed",
        "Stream types are `number`, `number in [lo, hi]`, `bool`, `vector(n)` (n ≥ 1, \
         optionally `in [lo, hi]`) and `discrete { A, B, ... }` with distinct names. Bounds \
         need lo ≤ hi. Built-in names (`len`, `t`) cannot be redeclared.";
    DuplicateName = "bd::duplicate-name", Error, "a name is defined twice",
        "Streams, constants, lets and BDs share one namespace, and every name may be defined \
         once. BD names must be unique because they name the columns of every output.";
    UnknownName = "bd::unknown-name", Error, "a name is not defined",
        "Names are streams (from `env` or `streams`), `const` and `let` definitions above \
         the use, a family index, or the built-ins `len` (episode length) and `t` (step \
         index). Inside `normalize`, `x` is the BD's value.";
    UnknownFunction = "bd::unknown-function", Error, "no function has this name",
        "Pointwise functions: log exp sqrt abs log1p sign min(a, b) max(a, b) clamp(x, lo, hi) \
         dot(u, v) norm(v) softmax(v) prev(e, default). Aggregates: sum count mean min max var \
         std first last changes discounted(e, gamma).";
    Arity = "bd::arity", Error, "a function got the wrong number of arguments",
        "Each function takes a fixed number of arguments; `min` and `max` take one (the \
         aggregate over the episode) or two (the pointwise minimum/maximum).";
    TypeMismatch = "bd::type-mismatch", Error, "a value has the wrong type",
        "Values are numbers, booleans, discrete choices, or vectors of numbers or booleans. \
         Arithmetic and functions need numbers, `and`/`or`/`not`/`where`/`if` conditions need \
         booleans, `has` and `in { }` need a discrete stream. Turn a boolean into a number with \
         `if p then 1 else 0`.";
    VectorLength = "bd::vector-length", Error, "vectors of different lengths meet",
        "Vectors combine element-wise with scalars and with vectors of the same length only. \
         Slice or index one side (`obs[0..3]`, `action[2]`) to make the lengths agree.";
    IndexRange = "bd::index-range", Error, "an index is outside the vector",
        "Indices are 0-based and slices `a..b` are half-open, so a vector(n) accepts indices \
         0..n-1 and slices with 0 ≤ a < b ≤ n.";
    UnknownAction = "bd::unknown-action", Error, "the discrete stream has no such name",
        "`action has NAME` needs a component of some action name (`LEFT` is a component of \
         `UPLEFT`); `action in { A, B }` and comparisons need exact names of the schema.";
    HasOnContinuous = "bd::has-continuous", Error, "`has`/`in` on a non-discrete value",
        "`has` and `in { }` test discrete actions by name. A continuous action is a number or \
         vector: compare it instead, e.g. `action[0] > 0`.";
    NotConstant = "bd::not-constant", Error, "a compile-time constant is needed",
        "`const` values, indices and slice bounds, `scale` and `in [lo, hi]` factors, the \
         discount `gamma` and `prev`'s default must be known at compile time: built only from \
         literals and other constants.";
    ConstEval = "bd::const-eval", Error, "a constant evaluates to NaN or infinity",
        "Constants are folded at compile time, and folding gave a non-finite value (a division \
         by zero, `log(0)`, an overflow). Nothing is silently clamped.";
    Level = "bd::level", Error, "a step-level value meets an episode-level one",
        "Stream values are step-level (one per step); aggregates and `len` are episode-level \
         (one per trajectory). A BD must be episode-level: aggregate step values with `sum`, \
         `mean`, `count`, ... Step and episode values cannot be mixed outside an aggregate.";
    NestedAggregate = "bd::nested-aggregate", Error, "an aggregate inside an aggregate",
        "The streamability rule: an aggregate's argument (and filter) must be step-level and \
         may not contain another aggregate, `len`, or a `let` that is one. This guarantees \
         every BD is a function of running accumulators, so the encoder exists. \
         `sum(a - mean(a))` needs two passes; write `var(a)` (times `len` for the sum).";
    NotStreamable = "bd::not-streamable", Error, "an aggregate with no fixed-size running state",
        "Every aggregate is a fold of a fixed number of running values (a count, a total, \
         Welford's moments), which is what lets the encoder feed the BD estimators at every step \
         and the evaluator run in one pass. An order statistic (`median`, `quantile`) has no such \
         state: it needs every selected step's value, so it is not offered. Use `mean`, \
         `min`/`max`, or the fraction of steps past a threshold (`count(e > c) / len`).";
    MisplacedFilter = "bd::misplaced-filter", Error, "`where` outside an aggregate's first argument",
        "A `where` filter selects the steps an aggregate folds: `mean(x where t >= 100)`. It \
         may follow only the first argument of an aggregate.";
    BadFamily = "bd::bad-family", Error, "an index family is empty or malformed",
        "`bd name[j in a..b] = ...` defines one scalar BD per j in the half-open range a..b, \
         which must not be empty; the body must be a scalar for each j.";
    NonFinite = "bd::non-finite", Error, "a BD evaluated to NaN or infinity on a trajectory",
        "A run-time error of `qsd eval` and the encoder: on some episode a sub-expression went \
         NaN or infinite (`log(0)`, a division by zero, an overflow), and the BD with it. The \
         report points at the sub-expression where it started and names the episode. Nothing is \
         silently clamped: guard the expression (`max(x, 1)`), or check the trajectory.";
    NoSteps = "bd::no-steps", Error, "an aggregate selected no step",
        "A run-time error: `mean`, `min`, `max`, `first`, `last`, `var` and `std` have no value \
         over zero steps, and on some episode the `where` filter selected none. Widen the filter, \
         or use `sum`/`count`, which are 0 over no steps.";
    Limit = "bd::limit", Error, "the spec exceeds a size limit",
        "The front end bounds what a spec may ask for, so that no small file can make qsd \
         allocate without bound: a spec file of at most 1 MiB, vector streams of at most \
         10,000 entries, at most 10,000 BDs (index families expanded), and at most 65,536 \
         values per step across the spec's expressions (the sum of their widths: the \
         evaluator keeps a chunk of steps of each). Real specs stay far below each; the \
         report names the one exceeded. See docs/language.md, \"Limits\".";
    NoEpisodes = "bd::no-episodes", Error, "the trajectory holds no episode",
        "A run-time error of `qsd eval`: the trajectory file holds no episode (an empty JSON \
         Lines file, or an NPZ whose `episode_lengths` is empty), so there is no BD value to \
         report, and no mean over episodes: it is refused rather than printed as 0. Check that \
         the file was written completely, e.g. `qsd rollout ENV --episodes N --out FILE`.";
    NoBd = "bd::no-bd", Error, "the spec defines no BD",
        "A spec must define at least one `bd NAME = expr`.";
    MaybeUndefined = "bd::maybe-undefined", Warning, "an operation may be undefined on the inferred range",
        "Interval analysis over the stream ranges (with `len` ≥ 1 and counts in [0, len]) found \
         that the argument of `log`, `sqrt`, `log1p` or a divisor may reach 0 or negatives, so \
         some trajectory could make the BD NaN or infinite — a run-time error. Guard it, e.g. \
         `max(x, 1)`, or ignore the warning if the stream cannot reach those values.";
    RangeOutside = "bd::range-outside", Warning, "a normalized BD may leave [0, 1]",
        "A BD with a normalization (`scale`, `in [lo, hi]`, `normalize`) is meant to land in \
         [0, 1], and interval analysis found it may not. Widen the bounds, clamp explicitly \
         with `clamp(...)`, or declare stream bounds that make it provable.";
    Unused = "bd::unused", Warning, "a `let` or `const` is never used",
        "The definition is not used by any BD. Remove it, or use it.";
}

impl Code {
    /// Codes raised when a spec is evaluated on a trajectory, not by `qsd check`.
    pub fn is_runtime(self) -> bool {
        matches!(self, Code::NonFinite | Code::NoSteps | Code::NoEpisodes)
    }

    /// Looks a code up by its id, with or without the `bd::` prefix.
    pub fn from_id(id: &str) -> Option<Code> {
        let id = id.strip_prefix("bd::").unwrap_or(id);
        Code::ALL.iter().copied().find(|c| &c.id()[4..] == id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_unique_and_prefixed() {
        let mut ids: Vec<_> = Code::ALL.iter().map(|c| c.id()).collect();
        assert!(ids.iter().all(|i| i.starts_with("bd::")));
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), Code::ALL.len());
        assert_eq!(Code::from_id("unknown-name"), Some(Code::UnknownName));
        assert_eq!(Code::from_id("bd::level"), Some(Code::Level));
    }
}
