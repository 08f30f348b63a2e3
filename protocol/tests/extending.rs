//! The book's "Extending" example at a tiny size: a registered environment and a catalogue
//! entry added from outside the crate are evaluated beside the built-in methods.

#[path = "../examples/extending.rs"]
mod example;

#[test]
fn a_downstream_env_and_method_run_through_the_protocol() {
    let rows = example::run(true).unwrap();
    let ids: Vec<&str> = rows.iter().map(|r| r.0.as_str()).collect();
    assert_eq!(ids, ["fb", "fb+layer", "fb+half"]);
    assert!(rows.iter().all(|(_, ret, cost)| ret.is_finite() && cost.is_finite()), "{rows:?}");
    assert!(envs::names().contains(&"Cart"), "the registered env is listed");
    assert!(envs::register("Cart", || Box::new(example::Cart::default())).is_err(), "a name is taken once");
}
