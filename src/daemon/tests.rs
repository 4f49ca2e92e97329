//! The hand-over of a restarted task (`after`): the new one starts once the old one has ended,
//! on a paused clock.

use super::*;
use std::sync::Mutex;
use std::sync::atomic::AtomicBool;

/// A task standing for the old writer: it holds its port until `hold` has passed, or for
/// ever.
fn old_task(held: &Arc<AtomicBool>, hold: Option<Duration>) -> JoinHandle<()> {
    let held = held.clone();
    held.store(true, Ordering::SeqCst);
    tokio::spawn(async move {
        match hold {
            Some(hold) => tokio::time::sleep(hold).await,
            None => std::future::pending().await,
        }
        held.store(false, Ordering::SeqCst);
    })
}

/// The new task, started by [`after`]: when it started, and whether the old one held on.
fn new_task(
    held: &Arc<AtomicBool>,
    old: Option<JoinHandle<()>>,
    cancel: CancellationToken,
) -> JoinHandle<Option<(Duration, bool)>> {
    let held = held.clone();
    let t0 = Instant::now();
    let started = Arc::new(Mutex::new(None));
    let task = {
        let started = started.clone();
        async move {
            *started.lock().unwrap() = Some((t0.elapsed(), held.load(Ordering::SeqCst)));
        }
    };
    tokio::spawn(async move {
        after(old, "test", cancel, task).await;
        *started.lock().unwrap()
    })
}

#[tokio::test(start_paused = true)]
async fn a_new_task_starts_once_the_old_one_has_ended() {
    let held = Arc::new(AtomicBool::new(false));
    let old = old_task(&held, Some(Duration::from_millis(300)));
    let started = new_task(&held, Some(old), CancellationToken::new());
    let (at, old_held) = started.await.unwrap().expect("the new task did not start");
    assert!(!old_held, "the new task started while the old one held on");
    assert_eq!(at, Duration::from_millis(300));
}

#[tokio::test(start_paused = true)]
async fn with_no_old_task_the_new_one_starts_at_once() {
    let held = Arc::new(AtomicBool::new(false));
    let started = new_task(&held, None, CancellationToken::new());
    assert_eq!(started.await.unwrap(), Some((Duration::ZERO, false)));
}

#[tokio::test(start_paused = true)]
async fn an_old_task_that_does_not_end_holds_the_new_one_up_for_the_grace_only() {
    let held = Arc::new(AtomicBool::new(false));
    let old = old_task(&held, None);
    let started = new_task(&held, Some(old), CancellationToken::new());
    assert_eq!(started.await.unwrap(), Some((HANDOVER_GRACE, true)));
}

#[tokio::test(start_paused = true)]
async fn a_new_task_cancelled_while_it_waits_never_starts() {
    let held = Arc::new(AtomicBool::new(false));
    let old = old_task(&held, None);
    let cancel = CancellationToken::new();
    let started = new_task(&held, Some(old), cancel.clone());
    tokio::time::sleep(Duration::from_millis(100)).await;
    cancel.cancel();
    assert_eq!(started.await.unwrap(), None);
}

#[tokio::test(start_paused = true)]
async fn two_reloads_in_a_row_keep_the_third_task_waiting_for_the_first() {
    // A holds its port for 1 s; B replaces it and is itself replaced (cancelled) at 100 ms by
    // C. C must not start before A has let go, though B never ran.
    let held = Arc::new(AtomicBool::new(false));
    let a = old_task(&held, Some(Duration::from_secs(1)));
    let cancel_b = CancellationToken::new();
    let b = tokio::spawn(after(Some(a), "test", cancel_b.clone(), async {
        panic!("B ran though it was replaced")
    }));
    tokio::time::sleep(Duration::from_millis(100)).await;
    cancel_b.cancel();
    let started = new_task(&held, Some(b), CancellationToken::new());
    let (at, a_held) = started.await.unwrap().expect("C did not start");
    assert!(!a_held, "C started while A held the port");
    assert_eq!(at, Duration::from_millis(900));
}
