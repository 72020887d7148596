//! `ask` queries: conditions `(prop op value)` joined by `&&` and `||`.
//!
//! # Comparison
//! - Two numbers (integers or floats) compare numerically: `1 == 1.0`; integers with each
//!   other exactly.
//! - Two words (strings or vocabs) compare as text, lexically for `<`, `<=`, `>`, `>=`.
//! - Any other pair (a number and a word, lists, blobs) is only equal when the values are
//!   the same; the ordering operators are false for it.
//! - A property the object does not have fails every condition, `!=` included (as OPC).
//! - `id` names the object's id, so `(id >= 3)` works although `id` is no stored property.

use std::borrow::Cow;
use std::cmp::Ordering;

use iolite_ports::Value;

use crate::database::{ID, Id, Property};

/// A comparison operator: `==`, `!=`, `<`, `<=`, `>` or `>=`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    /// `==`
    Eq,
    /// `!=`
    Ne,
    /// `<`
    Lt,
    /// `<=`
    Le,
    /// `>`
    Gt,
    /// `>=`
    Ge,
}

impl Op {
    /// The operator written as `word`; `None` for anything else.
    pub fn from_word(word: &str) -> Option<Self> {
        Some(match word {
            "==" => Op::Eq,
            "!=" => Op::Ne,
            "<" => Op::Lt,
            "<=" => Op::Le,
            ">" => Op::Gt,
            ">=" => Op::Ge,
            _ => return None,
        })
    }

    /// Whether a comparison that came out as `ord` (`None`: unordered and unequal) passes.
    fn passes(self, ord: Option<Ordering>) -> bool {
        use Ordering::{Equal, Greater, Less};
        match self {
            Op::Eq => ord == Some(Equal),
            Op::Ne => ord != Some(Equal),
            Op::Lt => ord == Some(Less),
            Op::Le => matches!(ord, Some(Less | Equal)),
            Op::Gt => ord == Some(Greater),
            Op::Ge => matches!(ord, Some(Greater | Equal)),
        }
    }
}

/// How `a` compares with `b`, by the rules of the [module documentation](self).
fn compare(a: &Value, b: &Value) -> Option<Ordering> {
    if let (Value::Int(x), Value::Int(y)) = (a, b) {
        return Some(x.cmp(y));
    }
    if let (Some(x), Some(y)) = (a.as_float(), b.as_float()) {
        return x.partial_cmp(&y);
    }
    if let (Some(x), Some(y)) = (a.as_word(), b.as_word()) {
        return Some(x.cmp(&y));
    }
    (a == b).then_some(Ordering::Equal)
}

/// One condition `(prop op value)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Condition {
    /// The property compared.
    pub prop: String,
    /// The operator.
    pub op: Op,
    /// The value the property is compared with (on the right of `op`).
    pub value: Value,
}

impl Condition {
    /// The condition `prop op value`.
    pub fn new(prop: &str, op: Op, value: Value) -> Self {
        Self {
            prop: prop.to_owned(),
            op,
            value,
        }
    }

    /// Whether object `id` with `props` meets the condition.
    pub fn holds(&self, id: Id, props: &[Property]) -> bool {
        let actual = if self.prop == ID {
            Some(Cow::Owned(Value::Int(id)))
        } else {
            props
                .iter()
                .find(|(n, _)| *n == self.prop)
                .map(|(_, v)| Cow::Borrowed(v))
        };
        actual.is_some_and(|v| self.op.passes(compare(&v, &self.value)))
    }
}

/// What `ask` looks for.
#[derive(Debug, Clone, PartialEq)]
pub enum Query {
    /// Every object: `ask (all)`.
    All,
    /// The objects that meet every condition of at least one group: `&&` joins conditions
    /// within a group, `||` separates groups, so `&&` binds tighter than `||`.
    AnyOf(Vec<Vec<Condition>>),
}

impl Query {
    /// Whether object `id` with `props` matches.
    pub fn matches(&self, id: Id, props: &[Property]) -> bool {
        match self {
            Query::All => true,
            Query::AnyOf(groups) => groups
                .iter()
                .any(|all| all.iter().all(|c| c.holds(id, props))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iolite_ports::{Bottle, Vocab};

    fn holds(value: impl Into<Value>, op: &str, with: impl Into<Value>) -> bool {
        let op = Op::from_word(op).unwrap();
        Condition::new("p", op, with.into()).holds(0, &[("p".into(), value.into())])
    }

    #[test]
    fn numbers_compare_numerically() {
        assert!(holds(2, "<", 10));
        assert!(holds(2, "<", 10.5));
        assert!(holds(1, "==", 1.0));
        assert!(holds(0.5, ">=", 0.5));
        assert!(holds(-3, "<=", -2));
        assert!(holds(7, "!=", 8));
        assert!(!holds(7, ">", 8));
        assert!(
            holds(i64::MAX, ">", i64::MAX - 1),
            "integers compare exactly"
        );
        assert!(!holds(f64::NAN, "==", f64::NAN));
        assert!(holds(f64::NAN, "!=", 1.0));
    }

    #[test]
    fn words_compare_as_text() {
        assert!(holds("octopus", "==", "octopus"));
        assert!(holds("car", "<", "cup"));
        assert!(holds("10", "<", "9"), "text, not numbers");
        assert!(holds(Vocab::new("obj").unwrap(), "==", "obj"));
        assert!(holds("car", "!=", "cup"));
    }

    #[test]
    fn other_values_are_only_equal_or_not() {
        let list = Value::List(Bottle::parse("1 2 3").unwrap());
        assert!(holds(list.clone(), "==", list.clone()));
        assert!(!holds(list.clone(), "<=", Value::List(Bottle::new())));
        assert!(holds(list, "!=", 1));
        assert!(!holds("12", "==", 12), "a word is no number");
        assert!(!holds("12", "<", 13));
    }

    #[test]
    fn a_missing_property_fails_every_condition() {
        for op in ["==", "!=", "<", "<=", ">", ">="] {
            let c = Condition::new("absent", Op::from_word(op).unwrap(), 1.into());
            assert!(!c.holds(0, &[("p".into(), 1.into())]), "{op}");
        }
        assert_eq!(Op::from_word("=~"), None);
    }

    #[test]
    fn and_binds_tighter_than_or() {
        let props: Vec<Property> = vec![("a".into(), 1.into()), ("b".into(), 2.into())];
        let c = |p: &str, v: i64| Condition::new(p, Op::Eq, v.into());
        // a == 9 && b == 2 || a == 1  →  (false && true) || true
        let q = Query::AnyOf(vec![vec![c("a", 9), c("b", 2)], vec![c("a", 1)]]);
        assert!(q.matches(0, &props));
        // a == 1 && b == 9 || a == 9  →  (true && false) || false
        let q = Query::AnyOf(vec![vec![c("a", 1), c("b", 9)], vec![c("a", 9)]]);
        assert!(!q.matches(0, &props));
        assert!(Query::All.matches(0, &[]));
    }
}
