//! Blocking code driven by a component, in lockstep: a coroutine on a thread.
//!
//! Algorithms written against a blocking robot trait (move, then observe, then ...) keep their
//! shape: they run on a [`Lockstep`] thread, and each blocking call is an ask
//! ([`Asker::ask`]) that the component carries out as a state machine on its inputs and ticks,
//! answering when it is done. After every answer the component waits for the thread's next
//! ask, so the two never run at once: the order of everything is set by the component's
//! inputs, and a run on the harness's mock clock repeats exactly. The thread does the
//! computing (IK, inference); every wait is the component's.

use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::JoinHandle;

/// The component's end: starts jobs, takes asks, gives answers.
pub struct Lockstep<Job, Ask, Answer> {
    jobs: Option<Sender<Job>>,
    asks: Receiver<Ask>,
    answers: Option<Sender<Answer>>,
    thread: Option<JoinHandle<()>>,
}

/// The thread's end: asks and waits for the answer.
pub struct Asker<Ask, Answer> {
    asks: Sender<Ask>,
    answers: Receiver<Answer>,
}

impl<Ask, Answer> Asker<Ask, Answer> {
    /// The component's answer to `ask`; `None` when the component is gone (the job should
    /// unwind as if cancelled).
    pub fn ask(&self, ask: Ask) -> Option<Answer> {
        self.asks.send(ask).ok()?;
        self.answers.recv().ok()
    }

    /// An ask that takes no answer (a job's end): the component goes on at once.
    pub fn tell(&self, ask: Ask) -> bool {
        self.asks.send(ask).is_ok()
    }
}

impl<Job, Ask, Answer> Lockstep<Job, Ask, Answer>
where
    Job: Send + 'static,
    Ask: Send + 'static,
    Answer: Send + 'static,
{
    /// A thread named `name` that runs `run` on each job started; `run` ends each job with a
    /// [`Asker::tell`] the component knows as the end.
    pub fn spawn(
        name: &str,
        mut run: impl FnMut(Job, &Asker<Ask, Answer>) + Send + 'static,
    ) -> std::io::Result<Self> {
        let (jobs_tx, jobs) = channel::<Job>();
        let (asks_tx, asks) = channel();
        let (answers, answers_rx) = channel();
        let thread = std::thread::Builder::new()
            .name(name.to_owned())
            .spawn(move || {
                let asker = Asker {
                    asks: asks_tx,
                    answers: answers_rx,
                };
                for job in jobs {
                    run(job, &asker);
                }
            })?;
        Ok(Lockstep {
            jobs: Some(jobs_tx),
            asks,
            answers: Some(answers),
            thread: Some(thread),
        })
    }

    /// Starts `job`; its first ask follows ([`Lockstep::next`]). False when the thread has
    /// ended (a panic).
    pub fn start(&self, job: Job) -> bool {
        self.jobs.as_ref().is_some_and(|j| j.send(job).is_ok())
    }

    /// Answers the pending ask; false when the thread has ended.
    pub fn answer(&self, answer: Answer) -> bool {
        self.answers
            .as_ref()
            .is_some_and(|a| a.send(answer).is_ok())
    }

    /// The thread's next ask, waiting for it; `None` when the thread has ended (a panic).
    pub fn next(&self) -> Option<Ask> {
        self.asks.recv().ok()
    }
}

impl<Job, Ask, Answer> Drop for Lockstep<Job, Ask, Answer> {
    fn drop(&mut self) {
        // No more jobs, and every ask of a job still running fails (it unwinds as
        // cancelled): the thread ends.
        self.jobs = None;
        self.answers = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn asks_and_answers_alternate_and_a_drop_ends_a_running_job() {
        // The job asks for numbers until it is told no; it reports the sum.
        let lockstep = Lockstep::<u32, Option<u32>, bool>::spawn("test", |n, asker| {
            let mut sum = 0;
            for i in 0..n {
                match asker.ask(Some(i)) {
                    Some(true) => sum += i,
                    _ => break,
                }
            }
            asker.tell(None);
            let _ = sum;
        })
        .unwrap();
        assert!(lockstep.start(3));
        let mut asked = Vec::new();
        while let Some(Some(i)) = lockstep.next() {
            asked.push(i);
            assert!(lockstep.answer(true));
        }
        assert_eq!(asked, [0, 1, 2]);
        // A job left waiting on an answer ends when the component goes.
        assert!(lockstep.start(100));
        assert_eq!(lockstep.next(), Some(Some(0)));
        drop(lockstep);
    }
}
