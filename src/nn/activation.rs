//! Element-wise activations: identity, ReLU, tanh, sigmoid.
//!
//! Each is applied in place, and its derivative is written in terms of the *output* only
//! (ReLU: `y > 0`, tanh: `1 − y²`, sigmoid: `y(1 − y)`), so a layer needs to keep just its
//! post-activation for the backward pass. Softmax and friends are not here.

use nalgebra::DMatrix;

use super::scalar::Scalar;

/// An element-wise activation function.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// `y = x`
    Identity,
    /// `y = max(x, 0)`; derivative 0 at 0
    Relu,
    /// `y = tanh(x)`
    Tanh,
    /// `y = 1 / (1 + e^{−x})`
    Sigmoid,
}

/// The logistic sigmoid, computed without overflow for large |x|.
#[inline]
pub fn sigmoid<T: Scalar>(x: T) -> T {
    if x >= T::zero() {
        T::one() / (T::one() + (-x).exp())
    } else {
        let e = x.exp();
        e / (T::one() + e)
    }
}

/// `ln(1 + e^x)` without overflow.
#[inline]
pub fn softplus<T: Scalar>(x: T) -> T {
    if x > T::zero() {
        x + (-x).exp().ln_1p()
    } else {
        x.exp().ln_1p()
    }
}

impl Activation {
    /// The activation of one value.
    #[inline]
    pub fn apply_scalar<T: Scalar>(self, x: T) -> T {
        match self {
            Activation::Identity => x,
            Activation::Relu => {
                if x > T::zero() {
                    x
                } else {
                    T::zero()
                }
            }
            Activation::Tanh => x.tanh(),
            Activation::Sigmoid => sigmoid(x),
        }
    }

    /// The derivative dy/dx, written in terms of the output `y`.
    #[inline]
    pub fn derivative_from_output<T: Scalar>(self, y: T) -> T {
        match self {
            Activation::Identity => T::one(),
            Activation::Relu => {
                if y > T::zero() {
                    T::one()
                } else {
                    T::zero()
                }
            }
            Activation::Tanh => T::one() - y * y,
            Activation::Sigmoid => y * (T::one() - y),
        }
    }

    /// Applies the activation in place to every entry of `m` (any shape).
    pub fn forward_inplace<T: Scalar>(self, m: &mut DMatrix<T>) {
        if self == Activation::Identity {
            return;
        }
        let data = m.as_mut_slice();
        crate::nn::simd::vectorized(move || {
            for v in data {
                *v = self.apply_scalar(*v);
            }
        });
    }

    /// Turns the gradient w.r.t. the output into the gradient w.r.t. the input, in place.
    ///
    /// `output` is the activation's output, `grad` has the same shape.
    pub fn backward_inplace<T: Scalar>(self, output: &DMatrix<T>, grad: &mut DMatrix<T>) {
        if self == Activation::Identity {
            return;
        }
        let (grad, out) = (grad.as_mut_slice(), output.as_slice());
        crate::nn::simd::vectorized(move || {
            for (g, y) in grad.iter_mut().zip(out) {
                *g *= self.derivative_from_output(*y);
            }
        });
    }
}
