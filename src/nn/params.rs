//! Parameter tensors: the [`ParamStore`] that holds every tensor of a model by
//! [`ParamId`], the soft target update (eq. 31), and [`ParamSliceMut`], one network's
//! tensors borrowed out of the store so that optimizers can run on different threads.

use super::matrix::Matrix;
use super::simd::multiversion;

/// Index of a parameter tensor in a [`ParamStore`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ParamId(pub(crate) usize);

impl ParamId {
    pub fn index(self) -> usize {
        self.0
    }
}

/// All parameter tensors of a model, by [`ParamId`], each with a name (for files and
/// error messages). Networks hold ids; the store holds the numbers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParamStore {
    names: Vec<String>,
    values: Vec<Matrix>,
}

impl ParamStore {
    pub fn new() -> Self {
        ParamStore::default()
    }

    pub fn add(&mut self, name: impl Into<String>, value: Matrix) -> ParamId {
        self.names.push(name.into());
        self.values.push(value);
        ParamId(self.values.len() - 1)
    }

    pub fn len(&self) -> usize {
        self.values.len()
    }

    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    pub fn ids(&self) -> impl Iterator<Item = ParamId> {
        (0..self.values.len()).map(ParamId)
    }

    pub fn name(&self, id: ParamId) -> &str {
        &self.names[id.0]
    }

    pub fn value(&self, id: ParamId) -> &Matrix {
        &self.values[id.0]
    }

    pub fn value_mut(&mut self, id: ParamId) -> &mut Matrix {
        &mut self.values[id.0]
    }

    /// Total number of scalar parameters.
    pub fn n_scalars(&self) -> usize {
        self.values.iter().map(Matrix::len).sum()
    }

    /// `dst ← τ src + (1 − τ) dst` for each pair (the soft target update, eq. 31).
    /// `τ = 1` copies.
    ///
    /// # Panics
    /// If a pair has different shapes or is the same tensor.
    pub fn soft_update(&mut self, dst: &[ParamId], src: &[ParamId], tau: f32) {
        assert_eq!(
            dst.len(),
            src.len(),
            "soft_update: {} targets, {} sources",
            dst.len(),
            src.len()
        );
        for (&d, &s) in dst.iter().zip(src) {
            assert_ne!(d, s, "soft_update: a tensor onto itself");
            let (sv, dv) = if s.0 < d.0 {
                let (lo, hi) = self.values.split_at_mut(d.0);
                (&lo[s.0], &mut hi[0])
            } else {
                let (lo, hi) = self.values.split_at_mut(s.0);
                (&hi[0], &mut lo[d.0])
            };
            assert_eq!(
                sv.shape(),
                dv.shape(),
                "soft_update: {} vs {}",
                self.names[s.0],
                self.names[d.0]
            );
            soft_update_tensor(dv, sv, tau);
        }
    }

    /// Mutable views of several networks' tensors at once (so that their optimizers can
    /// run on different threads). Each group must be consecutive ids, as every network's
    /// are (`Mlp::new` adds its layers in order), and the groups in ascending order
    /// without overlap.
    ///
    /// # Panics
    /// If a group is empty, not consecutive, or overlaps or precedes the one before.
    pub fn split_mut<const N: usize>(&mut self, groups: [&[ParamId]; N]) -> [ParamSliceMut<'_>; N] {
        let mut rest: &mut [Matrix] = &mut self.values;
        let mut offset = 0;
        std::array::from_fn(|k| {
            let ids = groups[k];
            let first = ids
                .first()
                .expect("ParamStore::split_mut: an empty group")
                .0;
            assert!(
                ids.iter().enumerate().all(|(i, p)| p.0 == first + i),
                "ParamStore::split_mut: group {k} is not consecutive"
            );
            assert!(
                first >= offset,
                "ParamStore::split_mut: group {k} overlaps or is out of order"
            );
            let tail = std::mem::take(&mut rest);
            let (_, tail) = tail.split_at_mut(first - offset);
            let (values, tail) = tail.split_at_mut(ids.len());
            rest = tail;
            offset = first + ids.len();
            ParamSliceMut { first, values }
        })
    }
}

/// The tensors of one network, borrowed mutably out of a [`ParamStore`]
/// ([`ParamStore::split_mut`]): `values[k]` is parameter `first + k`.
#[derive(Debug)]
pub struct ParamSliceMut<'a> {
    first: usize,
    pub(crate) values: &'a mut [Matrix],
}

impl ParamSliceMut<'_> {
    /// A shorter-lived view of the same tensors.
    pub fn reborrow(&mut self) -> ParamSliceMut<'_> {
        ParamSliceMut {
            first: self.first,
            values: &mut *self.values,
        }
    }

    /// Whether this slice holds exactly the parameters `ids`, in order.
    pub fn covers(&self, ids: &[ParamId]) -> bool {
        ids.len() == self.values.len() && ids.iter().enumerate().all(|(k, p)| p.0 == self.first + k)
    }

    /// `self ← τ src + (1 − τ) self`, tensor by tensor (eq. 31, as
    /// [`ParamStore::soft_update`]).
    ///
    /// # Panics
    /// If the two networks differ in tensor count or shapes.
    pub fn soft_update_from(&mut self, src: &ParamSliceMut<'_>, tau: f32) {
        assert_eq!(
            self.values.len(),
            src.values.len(),
            "soft_update_from: tensor counts"
        );
        for (k, (d, s)) in self.values.iter_mut().zip(src.values.iter()).enumerate() {
            let (dk, sk) = (self.first + k, src.first + k);
            assert_eq!(
                s.shape(),
                d.shape(),
                "soft_update_from: tensor {sk} vs {dk}"
            );
            soft_update_tensor(d, s, tau);
        }
    }
}

/// `dst ← τ src + (1 − τ) dst` on two tensors of one shape.
fn soft_update_tensor(dst: &mut Matrix, src: &Matrix, tau: f32) {
    if tau == 1.0 {
        dst.as_mut_slice().copy_from_slice(src.as_slice());
    } else {
        interpolate(dst.as_mut_slice(), src.as_slice(), tau);
    }
}

multiversion! {
    fn interpolate(dst: &mut [f32], src: &[f32], tau: f32) {
        for (x, &y) in dst.iter_mut().zip(src) {
            *x = tau * y + (1.0 - tau) * *x;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn soft_update_interpolates() {
        let mut store = ParamStore::new();
        let a = store.add("a", Matrix::from_vec(1, 2, vec![1.0, 2.0]));
        let b = store.add("b", Matrix::from_vec(1, 2, vec![3.0, -2.0]));
        store.soft_update(&[a], &[b], 0.25);
        assert_eq!(store.value(a).as_slice(), &[1.5, 1.0]);
        store.soft_update(&[b], &[a], 1.0);
        assert_eq!(store.value(b).as_slice(), &[1.5, 1.0]);
    }
}
