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

/// Anything made of named parameters: what optimisers, Polyak averaging and checkpoints work on.
pub trait Module {
    /// Every parameter, in a stable (`state_dict`) order.
    fn params(&self) -> Vec<&Param>;

    /// Every parameter, mutable, in the same order.
    fn params_mut(&mut self) -> Vec<&mut Param>;

    /// Calls `f` on every parameter in order without allocating (override where
    /// `params_mut` would allocate on a hot path).
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param)) {
        self.params_mut().into_iter().for_each(f);
    }

    /// Zeroes every gradient.
    fn zero_grad(&mut self) {
        self.visit_mut(&mut |p: &mut Param| p.zero_grad());
    }

    /// Number of scalar parameters.
    fn num_params(&self) -> usize {
        self.params().iter().map(|p| p.len()).sum()
    }

    /// Copies values from `(name, values)` pairs, as from a PyTorch `state_dict`.
    fn load_values<'a>(&mut self, named: impl IntoIterator<Item = (&'a str, &'a [f32])>) -> crate::Result<()>
    where
        Self: Sized,
    {
        let mut params = self.params_mut();
        for (name, values) in named {
            let p = params
                .iter_mut()
                .find(|p| p.name == name)
                .ok_or_else(|| crate::Error::UnknownParam(name.to_string()))?;
            if p.value.len() != values.len() {
                return Err(crate::Error::Shape {
                    what: "parameter",
                    expected: p.value.len(),
                    found: values.len(),
                });
            }
            p.value.copy_from_slice(values);
        }
        Ok(())
    }
}
