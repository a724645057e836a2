//! The named parameter store: every trainable tensor of a model, with its gradient.
//!
//! Layers register their tensors here by name (`"pi.l0.weight"`) and keep only a [`ParamId`];
//! optimisers, clipping, flat vectors and checkpoints then work over the whole store at once.
//! Gradients are accumulated by the layers' backward passes and cleared with
//! [`ParamStore::zero_grad`]. The store does no arithmetic of its own beyond norms.

use nalgebra::DMatrix;

use super::error::{NnError, Result};
use super::scalar::Scalar;

/// Index of one tensor in a [`ParamStore`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ParamId(pub usize);

/// Named trainable tensors with their gradients, in registration order.
#[derive(Debug, Clone, Default)]
pub struct ParamStore<T: Scalar> {
    names: Vec<String>,
    values: Vec<DMatrix<T>>,
    grads: Vec<DMatrix<T>>,
}

impl<T: Scalar> ParamStore<T> {
    /// An empty store.
    pub fn new() -> Self {
        Self {
            names: Vec::new(),
            values: Vec::new(),
            grads: Vec::new(),
        }
    }

    /// Registers `value` under `name` with a zero gradient of the same shape.
    pub fn add(&mut self, name: &str, value: DMatrix<T>) -> Result<ParamId> {
        if self.names.iter().any(|n| n == name) {
            return Err(NnError::DuplicateParameter {
                name: name.to_string(),
            });
        }
        let (r, c) = value.shape();
        self.names.push(name.to_string());
        self.values.push(value);
        self.grads.push(DMatrix::zeros(r, c));
        Ok(ParamId(self.names.len() - 1))
    }

    /// Number of tensors.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// True when no tensor is registered.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Total number of scalars over all tensors.
    pub fn num_scalars(&self) -> usize {
        self.values.iter().map(|v| v.len()).sum()
    }

    /// The id of the tensor called `name`, if any.
    pub fn id(&self, name: &str) -> Option<ParamId> {
        self.names.iter().position(|n| n == name).map(ParamId)
    }

    /// All ids in registration order.
    pub fn ids(&self) -> impl Iterator<Item = ParamId> + '_ {
        (0..self.names.len()).map(ParamId)
    }

    /// The name of tensor `id`.
    pub fn name(&self, id: ParamId) -> &str {
        &self.names[id.0]
    }

    /// The value of tensor `id`.
    pub fn value(&self, id: ParamId) -> &DMatrix<T> {
        &self.values[id.0]
    }

    /// The value of tensor `id`, mutable.
    pub fn value_mut(&mut self, id: ParamId) -> &mut DMatrix<T> {
        &mut self.values[id.0]
    }

    /// The accumulated gradient of tensor `id`, same shape as its value.
    pub fn grad(&self, id: ParamId) -> &DMatrix<T> {
        &self.grads[id.0]
    }

    /// The accumulated gradient of tensor `id`, mutable.
    pub fn grad_mut(&mut self, id: ParamId) -> &mut DMatrix<T> {
        &mut self.grads[id.0]
    }

    /// The value (shared) and gradient (mutable) of tensor `id` at once, for backward passes.
    pub fn value_and_grad_mut(&mut self, id: ParamId) -> (&DMatrix<T>, &mut DMatrix<T>) {
        (&self.values[id.0], &mut self.grads[id.0])
    }

    /// All values and gradients, mutable values, for optimiser steps.
    pub fn values_mut_and_grads(&mut self) -> (&mut [DMatrix<T>], &[DMatrix<T>]) {
        (&mut self.values, &self.grads)
    }

    /// All values and all gradients, both mutable (optimisers that also clear the gradients).
    pub fn values_and_grads_mut(&mut self) -> (&mut [DMatrix<T>], &mut [DMatrix<T>]) {
        (&mut self.values, &mut self.grads)
    }

    /// All gradients, mutable, for clipping.
    pub fn grads_mut(&mut self) -> &mut [DMatrix<T>] {
        &mut self.grads
    }

    /// Sets every gradient to zero (no allocation).
    pub fn zero_grad(&mut self) {
        for g in &mut self.grads {
            g.as_mut_slice().fill(T::zero());
        }
    }

    /// Copies every value of `other`, a store of the same layout (a clone or a shard copy),
    /// without allocating; gradients are left alone.
    pub fn copy_values_from(&mut self, other: &ParamStore<T>) -> Result<()> {
        self.check_layout(other)?;
        for (v, o) in self.values.iter_mut().zip(&other.values) {
            v.copy_from(o);
        }
        Ok(())
    }

    /// Adds every gradient of `other`, a store of the same layout, to this store's gradients
    /// (how shard gradients are summed, in a fixed order).
    pub fn add_grads_from(&mut self, other: &ParamStore<T>) -> Result<()> {
        self.check_layout(other)?;
        for (g, o) in self.grads.iter_mut().zip(&other.grads) {
            *g += o;
        }
        Ok(())
    }

    fn check_layout(&self, other: &ParamStore<T>) -> Result<()> {
        if self.names != other.names {
            return Err(NnError::InvalidArgument {
                what: "parameter store".into(),
                message: format!(
                    "stores differ: {} tensors vs {} (or other names)",
                    self.names.len(),
                    other.names.len()
                ),
            });
        }
        for (k, (a, b)) in self.values.iter().zip(&other.values).enumerate() {
            if a.shape() != b.shape() {
                return Err(NnError::TensorMismatch {
                    name: self.names[k].clone(),
                    expected: format!("{:?}", a.shape()),
                    got: format!("{:?}", b.shape()),
                });
            }
        }
        Ok(())
    }

    /// The Euclidean norm of all gradients together.
    pub fn grad_norm(&self) -> T {
        let sq: T = self
            .grads
            .iter()
            .map(|g| g.norm_squared())
            .fold(T::zero(), |a, b| a + b);
        sq.sqrt()
    }
}
