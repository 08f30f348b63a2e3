//! Named parameters: f32 tensors in PyTorch layout with their gradients.

/// A named, row-major f32 tensor and its gradient (PyTorch layout: a Linear weight is
/// `[out, in]`, named like a `state_dict` entry, e.g. `"0.weight"`).
#[derive(Clone, Debug, PartialEq)]
pub struct Param {
    /// Stable name, as in a PyTorch `state_dict`.
    pub name: String,
    /// Shape.
    pub shape: Vec<usize>,
    /// Values.
    pub value: Vec<f32>,
    /// Accumulated gradient (same length as `value`).
    pub grad: Vec<f32>,
}

impl Param {
    /// A parameter with the given values and a zero gradient.
    pub fn new(name: impl Into<String>, shape: Vec<usize>, value: Vec<f32>) -> Self {
        debug_assert_eq!(shape.iter().product::<usize>(), value.len());
        let grad = vec![0.0; value.len()];
        Self { name: name.into(), shape, value, grad }
    }

    /// Number of scalars.
    pub fn len(&self) -> usize {
        self.value.len()
    }

    /// Whether the tensor has no elements.
    pub fn is_empty(&self) -> bool {
        self.value.is_empty()
    }

    /// Sets the gradient to zero.
    pub fn zero_grad(&mut self) {
        self.grad.fill(0.0);
    }
}
