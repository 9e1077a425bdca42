//! A table derived from one build of the grid, readable only while that build
//! stands: [`Cache::get`] is `None` from the moment the cache is invalidated
//! (by the next build or a renumbering) until it is made again, so a stale
//! table cannot be read. The allocation is kept for the next rebuild.

/// A value made from the current build of the grid, or nothing.
#[derive(Clone, Debug, Default)]
pub struct Cache<T> {
    /// The value of the current build, when made.
    current: Option<T>,
    /// The allocation of an invalidated value, reused by the next rebuild.
    spare: Option<T>,
}

impl<T: Default> Cache<T> {
    /// The value, when it describes the current build.
    #[inline]
    pub fn get(&self) -> Option<&T> {
        self.current.as_ref()
    }

    /// Marks the value stale (it can no longer be read).
    pub fn invalidate(&mut self) {
        if let Some(v) = self.current.take() {
            self.spare = Some(v);
        }
    }

    /// Makes the value again in the kept allocation: `build` fills it and
    /// returns whether it is valid (false leaves the cache empty).
    pub fn rebuild(&mut self, build: impl FnOnce(&mut T) -> bool) {
        self.invalidate();
        let mut v = self.spare.take().unwrap_or_default();
        if build(&mut v) {
            self.current = Some(v);
        } else {
            self.spare = Some(v);
        }
    }

    /// Takes the current value out (the cache is then empty); for tests that
    /// compare a query with and without it.
    #[cfg(test)]
    pub fn take(&mut self) -> Option<T> {
        self.current.take()
    }

    /// Puts back a value taken by [`Cache::take`].
    #[cfg(test)]
    pub fn put(&mut self, v: Option<T>) {
        self.current = v;
    }
}

#[cfg(test)]
mod tests {
    use super::Cache;

    /// A value is readable only between a successful rebuild and the next
    /// invalidation, and a failed rebuild leaves nothing readable.
    #[test]
    fn stale_values_cannot_be_read() {
        let mut c: Cache<Vec<u32>> = Cache::default();
        assert!(c.get().is_none());
        c.rebuild(|v| {
            v.push(7);
            true
        });
        assert_eq!(c.get(), Some(&vec![7]));
        c.invalidate();
        assert!(c.get().is_none());
        // The allocation comes back with its old contents, for the builder to overwrite.
        c.rebuild(|v| {
            assert_eq!(v, &vec![7]);
            v.clear();
            false
        });
        assert!(c.get().is_none());
    }
}
