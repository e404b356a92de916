//! The values of one instance's variables, indexed by value reference.

use serde::{Deserialize, Serialize};

use crate::vars::{Value, Var};

/// Every variable's current value, at the position of its value reference, and the texts of
/// the String variables (empty for the others).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Values(pub Vec<Value>, #[serde(default)] pub Vec<String>);

impl Values {
    /// The start values of `table`.
    pub fn new(table: &[Var]) -> Self {
        Self(
            table.iter().map(|v| v.start).collect(),
            vec![String::new(); table.len()],
        )
    }

    /// The text of the String variable at `i` (empty when `i` is not one).
    pub fn text(&self, i: usize) -> &str {
        self.1.get(i).map_or("", String::as_str)
    }

    /// The real at `i` (NaN when `i` is not a real: a programming error the tests catch).
    pub fn real(&self, i: usize) -> f64 {
        match self.0.get(i) {
            Some(Value::Real(x)) => *x,
            _ => f64::NAN,
        }
    }

    /// The integer at `i` (0 when `i` is not an integer).
    pub fn int(&self, i: usize) -> i32 {
        match self.0.get(i) {
            Some(Value::Integer(x)) => *x,
            _ => 0,
        }
    }

    /// The boolean at `i` (false when `i` is not a boolean).
    pub fn boolean(&self, i: usize) -> bool {
        matches!(self.0.get(i), Some(Value::Boolean(true)))
    }

    /// Sets the real at `i`.
    pub fn set_real(&mut self, i: usize, x: f64) {
        if let Some(Value::Real(r)) = self.0.get_mut(i) {
            *r = x;
        }
    }

    /// Sets the integer at `i`.
    pub fn set_int(&mut self, i: usize, x: i32) {
        if let Some(Value::Integer(r)) = self.0.get_mut(i) {
            *r = x;
        }
    }

    /// Sets the boolean at `i`.
    pub fn set_bool(&mut self, i: usize, x: bool) {
        if let Some(Value::Boolean(r)) = self.0.get_mut(i) {
            *r = x;
        }
    }
}
