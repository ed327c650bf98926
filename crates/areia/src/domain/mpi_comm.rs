//! [`Comm`] over MPI (rsmpi): one subdomain per process of
//! `MPI_COMM_WORLD`.

use mpi::datatype::{Partition, PartitionMut};
use mpi::traits::*;

use super::Comm;

/// The world communicator of an initialised MPI environment; MPI is
/// finalised when it is dropped.
pub struct MpiComm {
    // dropped before the universe, which finalises MPI
    world: mpi::topology::SimpleCommunicator,
    _universe: mpi::environment::Universe,
}

impl MpiComm {
    /// Initialises MPI (`None` if it already was, in this process).
    pub fn init() -> Option<Self> {
        let universe = mpi::initialize()?;
        let world = universe.world();
        Some(Self {
            world,
            _universe: universe,
        })
    }

    fn all_to_all<T: Equivalence + Default + Clone>(&self, out: Vec<Vec<T>>) -> Vec<Vec<T>> {
        let n = self.size();
        assert_eq!(out.len(), n, "one buffer per rank");
        let counts: Vec<mpi::Count> = out
            .iter()
            .map(|b| mpi::Count::try_from(b.len()).expect("a buffer under 2^31 items"))
            .collect();
        let mut recv_counts = vec![0 as mpi::Count; n];
        self.world
            .all_to_all_into(&counts[..], &mut recv_counts[..]);
        let displs = |c: &[mpi::Count]| -> Vec<mpi::Count> {
            c.iter()
                .scan(0, |acc, &x| {
                    let d = *acc;
                    *acc += x;
                    Some(d)
                })
                .collect()
        };
        let (sd, rd) = (displs(&counts), displs(&recv_counts));
        // buffers with storage of their own even when empty: two empty
        // vectors share one dangling address, and Open MPI refuses a send
        // buffer that is the receive buffer (MPI_ERR_ARG)
        let sent: usize = out.iter().map(Vec::len).sum();
        let mut send: Vec<T> = Vec::with_capacity(sent.max(1));
        for b in &out {
            send.extend_from_slice(b);
        }
        let total: usize = recv_counts.iter().map(|&c| c as usize).sum();
        let mut recv = vec![T::default(); total.max(1)];
        {
            let s = Partition::new(&send[..], &counts[..], &sd[..]);
            let mut r = PartitionMut::new(&mut recv[..total], &recv_counts[..], &rd[..]);
            self.world.all_to_all_varcount_into(&s, &mut r);
        }
        let mut got = Vec::with_capacity(n);
        let mut rest = &recv[..];
        for &c in &recv_counts {
            let (a, b) = rest.split_at(c as usize);
            got.push(a.to_vec());
            rest = b;
        }
        got
    }
}

impl Comm for MpiComm {
    fn rank(&self) -> usize {
        self.world.rank() as usize
    }
    fn size(&self) -> usize {
        self.world.size() as usize
    }
    fn any(&self, x: bool) -> bool {
        let mine = i32::from(x);
        let mut all = 0i32;
        self.world
            .all_reduce_into(&mine, &mut all, mpi::collective::SystemOperation::max());
        all != 0
    }
    fn exchange(&self, out: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        self.all_to_all(out)
    }
    fn exchange_f64(&self, out: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
        self.all_to_all(out)
    }
    fn exchange_known_f64(&self, out: Vec<Vec<f64>>, recv_len: &[usize]) -> Vec<Vec<f64>> {
        let me = self.rank();
        let mut got: Vec<Vec<f64>> = recv_len.iter().map(|&l| vec![0.0; l]).collect();
        let talks = |d: usize, b: &Vec<f64>| d != me && !b.is_empty();
        let n = out.iter().enumerate().filter(|&(d, b)| talks(d, b)).count()
            + got.iter().enumerate().filter(|&(s, b)| talks(s, b)).count();
        mpi::request::multiple_scope(n, |scope, requests| {
            for (s, buf) in got.iter_mut().enumerate() {
                if s != me && !buf.is_empty() {
                    let from = self.world.process_at_rank(s as mpi::Rank);
                    requests.add(from.immediate_receive_into(scope, &mut buf[..]));
                }
            }
            for (d, buf) in out.iter().enumerate() {
                if talks(d, buf) {
                    let to = self.world.process_at_rank(d as mpi::Rank);
                    requests.add(to.immediate_send(scope, &buf[..]));
                }
            }
            let mut done = Vec::with_capacity(n);
            requests.wait_all(&mut done);
        });
        if !out[me].is_empty() {
            got[me].clone_from(&out[me]);
        }
        got
    }
    fn sum_f64(&self, x: Vec<f64>) -> Vec<f64> {
        let mut sum = vec![0.0; x.len()];
        self.world.all_reduce_into(
            &x[..],
            &mut sum[..],
            mpi::collective::SystemOperation::sum(),
        );
        sum
    }
}
