//! Who may change the daemon's state (INTERFACE.md §3, "Requests"): reading reports is for
//! whoever may open the socket (group `gyrolat`), but `reset` drops everyone's averaging, so it
//! is honoured only for a peer that is root, the daemon's own user, or a member of
//! `[publish] control_group`. The peer is what the kernel says of the connecting process
//! (`SO_PEERCRED`, at connect), not anything the client claims.

use nix::unistd::{Gid, Group, Uid, User};

/// The credentials of a connected client, as the kernel gave them at connect.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Peer {
    /// Its effective user.
    pub(crate) uid: u32,
    /// Its effective group.
    pub(crate) gid: u32,
}

/// Whether `peer` may send `reset` under `control_group` (empty: none but root and our user);
/// `Err` says why not, for the client's `ERROR` line. Blocking: it reads the user and group
/// databases (NSS), so it runs off the daemon's thread.
pub(crate) fn may_reset(peer: Peer, control_group: &str) -> Result<(), String> {
    if peer.uid == 0 || peer.uid == Uid::effective().as_raw() {
        return Ok(());
    }
    let who = format!("uid {}", peer.uid);
    let refused = |why: String| {
        Err(format!(
            "reset refused: {who} is not root, the daemon's user or {why}; averaging goes on"
        ))
    };
    if control_group.is_empty() {
        return refused("anyone allowed ([publish] control_group is empty)".into());
    }
    let group = match Group::from_name(control_group) {
        Ok(Some(g)) => g,
        Ok(None) => {
            return refused(format!(
                "in group {control_group} ([publish] control_group), which does not exist"
            ));
        }
        Err(e) => return refused(format!("in group {control_group} (looking it up: {e})")),
    };
    let member = || match User::from_uid(Uid::from_raw(peer.uid)) {
        Ok(Some(u)) => u.gid == group.gid || group.mem.contains(&u.name),
        _ => false,
    };
    if Gid::from_raw(peer.gid) == group.gid || member() {
        Ok(())
    } else {
        refused(format!(
            "a member of group {control_group} ([publish] control_group)"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn root_and_our_own_user_may_always() {
        let us = Uid::effective().as_raw();
        for uid in [0, us] {
            assert_eq!(may_reset(Peer { uid, gid: 12345 }, ""), Ok(()));
        }
    }

    #[test]
    fn others_are_told_why_not() {
        // A uid that is neither root nor us, in no group of that name.
        let other = Peer {
            uid: Uid::effective().as_raw().wrapping_add(4242),
            gid: 4242,
        };
        let empty = may_reset(other, "").unwrap_err();
        assert!(empty.contains("control_group is empty"), "{empty}");
        let missing = may_reset(other, "no-such-group-gyrolat").unwrap_err();
        assert!(missing.contains("does not exist"), "{missing}");
        // The group whose gid the peer has is enough (root's group 0 exists everywhere).
        let root_group = Group::from_gid(Gid::from_raw(0)).unwrap().unwrap().name;
        assert_eq!(may_reset(Peer { gid: 0, ..other }, &root_group), Ok(()));
        let not_member = may_reset(other, &root_group).unwrap_err();
        assert!(not_member.contains("a member of group"), "{not_member}");
    }
}
