//! The iceoryx2 service type every beatforce process uses.
//!
//! It is iceoryx2 0.10's `ipc::Service` (POSIX shared memory, Unix-socket
//! events, file-lock monitoring, single-threaded ports) with one change:
//! node IDs do not come from iceoryx2's *global management segment*.
//!
//! ## Why
//!
//! `ipc::Service` draws each node's ID from a node counter in a persistent
//! segment, `/dev/shm/<prefix>node.0_10_0.global_mgmt`, which iceoryx2
//! creates with global access on purpose: its final `fchmod` makes it
//! `rw-rw-rw-`, independent of the umask. While a session runs, any local
//! user could open it and keep it open. Taking the bits off after the fact
//! leaves a window in which the file is world-writable (a watcher saw it
//! in 2 of 3,388 samples over a fault campaign). [`SessionService`] never
//! creates that segment, so every file of a session is owner-only from
//! its creation (requirement SAF-ACCESS-1, docs/SAFETY.md).
//!
//! ## What replaces the counter
//!
//! A node's ID is [`UniqueSystemId::new`], the generator `ipc::Service`
//! already uses for every other entity: process ID, creation time
//! (nanoseconds) and a process-local counter. Two live processes of one
//! machine never share a process ID, and one process never repeats its
//! counter, so IDs stay unique among the nodes of a session; the ID still
//! yields the node's process ID and creation time, which iceoryx2's dead-node
//! detection reads. What the global counter adds — uniqueness across PID
//! namespaces (containers sharing `/dev/shm`) — is outside what a session
//! does: all its processes are children of one supervisor.
//!
//! The type relies on iceoryx2 0.10's `service::Service` trait, whose
//! associated types are public; the iceoryx2 crates are pinned to exactly
//! 0.10.0 in the workspace so an upgrade has to revisit this file.

use core::fmt::Debug;

use iceoryx2::config::Config;
use iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
use iceoryx2::unique_id_generator::{
    Entity, UniqueId, UniqueIdGenerator, UniqueIdGeneratorDetailsError,
    UniqueIdGeneratorGenerateError,
};
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use iceoryx2_cal::{
    arc_sync_policy, bag, dynamic_storage, event, hash, monitoring, reactor,
    resizable_shared_memory, serialize, shared_memory, static_storage, zero_copy_connection,
};

/// iceoryx2's `ipc::Service` without the world-writable global management
/// segment (see the module docs).
#[derive(Debug, Clone)]
pub struct SessionService {}

impl iceoryx2::service::Service for SessionService {
    type StaticStorage = static_storage::recommended::Ipc;
    type ConfigSerializer = serialize::recommended::Recommended;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::PersistentIpc<T>;
    type Bag = bag::recommended::Recommended;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<T>;
    type ServiceNameHasher = hash::recommended::Recommended;
    type SharedMemory = shared_memory::recommended::Ipc<PoolAllocator>;
    type ResizableSharedMemory = resizable_shared_memory::recommended::Ipc<PoolAllocator>;
    type Connection = zero_copy_connection::recommended::Ipc;
    type Event = event::recommended::Ipc;
    type Monitoring = monitoring::recommended::Ipc;
    type Reactor = reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> =
        arc_sync_policy::single_threaded::SingleThreaded<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<KeyType>;
    type BlackboardPayload = shared_memory::recommended::Ipc<BumpAllocator>;
    type UniqueId = ProcessLocalId;
}

impl iceoryx2::service::internal::ServiceInternal<SessionService> for SessionService {}

/// The unique-ID generator of [`SessionService`]: [`UniqueSystemId::new`]
/// for every entity, nodes included.
#[derive(Debug, Clone, Copy)]
pub struct ProcessLocalId;

impl UniqueIdGenerator for ProcessLocalId {
    fn generate<S: iceoryx2::service::Service>(
        _entity: Entity,
        _config: &Config,
    ) -> Result<UniqueId, UniqueIdGeneratorGenerateError> {
        let id =
            UniqueSystemId::new().map_err(|_| UniqueIdGeneratorGenerateError::GenerationError)?;
        // SAFETY: `UniqueSystemId` values are unique among live processes
        // (process ID, creation time, process-local counter): the contract
        // `from_raw_id` asks for, and exactly what `ipc::Service` passes it
        // for every entity other than a node.
        Ok(unsafe { UniqueId::from_raw_id(id.value()) })
    }

    fn pid(
        id: UniqueId,
    ) -> Result<iceoryx2_bb_posix::process::ProcessId, UniqueIdGeneratorDetailsError> {
        Ok(UniqueSystemId::from(id.value()).pid())
    }

    fn creation_time(
        id: UniqueId,
    ) -> Result<iceoryx2_bb_posix::clock::Time, UniqueIdGeneratorDetailsError> {
        Ok(UniqueSystemId::from(id.value()).creation_time())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_unique_and_carry_the_process_id() {
        let cfg = Config::default();
        let name = iceoryx2::node::node_name::NodeName::new("n").expect("name");
        let a = ProcessLocalId::generate::<SessionService>(Entity::Node(name.clone()), &cfg)
            .expect("a");
        let b = ProcessLocalId::generate::<SessionService>(Entity::Node(name), &cfg).expect("b");
        assert_ne!(a.value(), b.value());
        assert_eq!(
            ProcessLocalId::pid(a).expect("pid").value() as u32,
            std::process::id()
        );
    }
}
