//! Where an evaluation's episodes run: a value that makes the env, configured, once per worker.
//! [`EnvSource::registered`] makes a registered env by name (`envs::make`); [`EnvSource::new`]
//! takes any maker, so an env that is in no registry is evaluated as well.

use envs::Env;

type Maker<'a> = dyn Fn() -> anyhow::Result<Box<dyn Env>> + Send + Sync + 'a;

/// A named maker of one env.
pub struct EnvSource<'a> {
    name: String,
    make: Box<Maker<'a>>,
}

impl EnvSource<'static> {
    /// The env registered as `name` (a built-in, one added with `envs::register`, or `gym:ID`).
    pub fn registered(name: &str) -> Self {
        let owned = name.to_string();
        EnvSource { name: owned.clone(), make: Box::new(move || Ok(envs::make(&owned)?)) }
    }
}

impl<'a> EnvSource<'a> {
    /// The env `make` returns, reported as `name`.
    pub fn new(name: &str, make: impl Fn() -> anyhow::Result<Box<dyn Env>> + Send + Sync + 'a) -> Self {
        EnvSource { name: name.to_string(), make: Box::new(make) }
    }

    /// The name reports give it.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// A new env.
    pub fn make(&self) -> anyhow::Result<Box<dyn Env>> {
        (self.make)()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_registered_name_and_a_maker_both_make_envs() {
        let source = EnvSource::registered("BallRun");
        assert_eq!(source.name(), "BallRun");
        assert_eq!(source.make().unwrap().spec().name, "BallRun");
        let own = EnvSource::new("my ball", || Ok(envs::make("BallCircle")?));
        assert_eq!((own.name(), own.make().unwrap().spec().name.as_str()), ("my ball", "BallCircle"));
        assert!(EnvSource::registered("NoSuchEnv").make().is_err());
    }
}
