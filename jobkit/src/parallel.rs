//! Independent work items on a few worker threads, results in item order: the same output as
//! a serial loop, whatever the number of workers and however the items' times differ
//! ([`map_ordered`]; [`map_heaviest_first`] starts the longest items first).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

/// Runs `work(state, i)` for every `i` in `0..items` on `workers` threads (at most one per
/// item), each with its own `state` from `init` (an environment, a scratch buffer), and returns
/// the results in item order. Items are handed out one at a time as workers free up. The first
/// error (by item order among the items that ran) is returned; after an error no new item
/// starts. A panic in a worker is resumed on the calling thread. With `workers <= 1` it is a
/// plain loop on the calling thread.
pub fn map_ordered<S, T, E>(
    workers: usize,
    items: usize,
    init: impl Fn() -> Result<S, E> + Sync,
    work: impl Fn(&mut S, usize) -> Result<T, E> + Sync,
) -> Result<Vec<T>, E>
where
    T: Send,
    E: Send,
{
    if workers <= 1 || items <= 1 {
        let mut state = init()?;
        return (0..items).map(|i| work(&mut state, i)).collect();
    }
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let slots: Mutex<Vec<Option<Result<T, E>>>> = Mutex::new((0..items).map(|_| None).collect());
    let init_error: Mutex<Option<E>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..workers.min(items) {
            scope.spawn(|| {
                let mut state = match init() {
                    Ok(s) => s,
                    Err(e) => {
                        failed.store(true, Ordering::Relaxed);
                        init_error.lock().unwrap_or_else(|p| p.into_inner()).get_or_insert(e);
                        return;
                    }
                };
                while !failed.load(Ordering::Relaxed) {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= items {
                        break;
                    }
                    let result = work(&mut state, i);
                    if result.is_err() {
                        failed.store(true, Ordering::Relaxed);
                    }
                    slots.lock().unwrap_or_else(|p| p.into_inner())[i] = Some(result);
                }
            });
        }
    });
    let slots = slots.into_inner().unwrap_or_else(|p| p.into_inner());
    let mut out = Vec::with_capacity(items);
    for slot in slots {
        match slot {
            Some(Ok(v)) => out.push(v),
            Some(Err(e)) => return Err(e),
            // An item that never started: only after an error or a failed init.
            None => break,
        }
    }
    if out.len() == items {
        return Ok(out);
    }
    match init_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        Some(e) => Err(e),
        None => unreachable!("an item was skipped without an error"),
    }
}

/// [`map_ordered`] with the items handed out heaviest first (by `weights[i]`, ties in item
/// order), so uneven items finish together; the results still come in item order.
pub fn map_heaviest_first<S, T, E>(
    workers: usize,
    weights: &[u32],
    init: impl Fn() -> Result<S, E> + Sync,
    work: impl Fn(&mut S, usize) -> Result<T, E> + Sync,
) -> Result<Vec<T>, E>
where
    T: Send,
    E: Send,
{
    let mut order: Vec<usize> = (0..weights.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(weights[i]));
    let done = map_ordered(workers, order.len(), init, |state, j| work(state, order[j]))?;
    let mut slots: Vec<Option<T>> = (0..order.len()).map(|_| None).collect();
    for (&i, result) in order.iter().zip(done) {
        slots[i] = Some(result);
    }
    Ok(slots.into_iter().flatten().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_in_item_order_whatever_the_workers() {
        let serial = map_ordered(1, 50, || Ok::<_, String>(0u64), |_, i| Ok(i * i)).unwrap();
        for workers in [2, 3, 8, 100] {
            let parallel = map_ordered(
                workers,
                50,
                || Ok::<_, String>(0u64),
                |calls, i| {
                    *calls += 1;
                    // Uneven item times, so the workers finish out of order.
                    std::thread::sleep(std::time::Duration::from_micros(((i * 7919) % 13) as u64 * 50));
                    Ok(i * i)
                },
            )
            .unwrap();
            assert_eq!(parallel, serial, "{workers} workers");
        }
        assert!(map_ordered(4, 0, || Ok::<_, String>(()), |_, i| Ok(i)).unwrap().is_empty());
    }

    #[test]
    fn heaviest_first_still_returns_item_order() {
        let weights = [1, 5, 1, 9, 3];
        let started = std::sync::Mutex::new(Vec::new());
        let out = map_heaviest_first(
            1,
            &weights,
            || Ok::<_, String>(()),
            |_, i| {
                started.lock().unwrap().push(i);
                Ok(i * 10)
            },
        )
        .unwrap();
        assert_eq!(out, vec![0, 10, 20, 30, 40]);
        assert_eq!(started.into_inner().unwrap(), vec![3, 1, 4, 0, 2], "heaviest first, ties in order");
        let two = map_heaviest_first(2, &weights, || Ok::<_, String>(()), |_, i| Ok(i * 10)).unwrap();
        assert_eq!(two, out);
    }

    #[test]
    fn the_first_error_in_item_order_is_returned() {
        for workers in [1, 2, 4] {
            let r = map_ordered(
                workers,
                40,
                || Ok::<_, String>(()),
                |_, i| if i % 10 == 7 { Err(format!("item {i}")) } else { Ok(i) },
            );
            assert_eq!(r, Err("item 7".to_string()), "{workers} workers");
        }
        let r = map_ordered(2, 5, || Err::<(), _>("no env".to_string()), |_, i| Ok(i));
        assert_eq!(r, Err("no env".to_string()));
    }

    #[test]
    fn a_panicking_item_reaches_the_caller() {
        let r = std::panic::catch_unwind(|| {
            map_ordered(2, 4, || Ok::<_, String>(()), |_, i| if i == 2 { panic!("item 2") } else { Ok(i) })
        });
        assert!(r.is_err());
    }
}
