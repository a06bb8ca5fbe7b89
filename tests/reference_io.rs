//! Atomic output and the trajectory CSV format.

use glam::DVec3;
use regcloth::io::write_atomic;
use regcloth::system::Topology;
use regcloth::Trajectory;

fn names(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn failed_write_leaves_no_file_and_keeps_the_old_one() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.csv");
    let r = write_atomic(&path, |w| {
        w.write_all(b"half a file")?;
        Err(std::io::Error::other("disk on fire"))
    });
    let msg = r.unwrap_err().to_string();
    assert!(msg.contains("out.csv") && msg.contains("disk on fire"), "{msg}");
    assert!(names(dir.path()).is_empty(), "left {:?}", names(dir.path()));

    std::fs::write(&path, "old").unwrap();
    assert!(write_atomic(&path, |_| Err(std::io::Error::other("no"))).is_err());
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
    assert_eq!(names(dir.path()), vec!["out.csv"]);

    write_atomic(&path, |w| w.write_all(b"new")).unwrap();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "new");
    assert_eq!(names(dir.path()), vec!["out.csv"]);
}

#[cfg(unix)]
#[test]
fn atomic_writes_go_through_links_and_refuse_what_is_not_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let (target, link) = (dir.path().join("target.csv"), dir.path().join("link.csv"));
    std::fs::write(&target, "old").unwrap();
    std::os::unix::fs::symlink(&target, &link).unwrap();
    write_atomic(&link, |w| w.write_all(b"new")).unwrap();
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink(), "the link stays a link");
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "new", "its target gets the new contents");

    let sub = dir.path().join("sub");
    std::fs::create_dir(&sub).unwrap();
    let fifo = dir.path().join("fifo");
    assert!(std::process::Command::new("mkfifo").arg(&fifo).status().is_ok_and(|s| s.success()));
    for (path, what) in [(&sub, "a directory"), (&fifo, "FIFO")] {
        let mut ran = false;
        let msg = write_atomic(path, |_| {
            ran = true;
            Ok(())
        })
        .unwrap_err()
        .to_string();
        assert!(msg.contains(what) && msg.contains("not a regular file"), "{msg}");
        assert!(!ran, "refused before writing");
    }
    assert!(sub.is_dir());
    assert!(!std::fs::symlink_metadata(&fifo).unwrap().is_file(), "the FIFO stays a FIFO");
}

#[cfg(unix)]
#[test]
fn atomic_files_get_ordinary_permissions() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a/b/new.txt");
    write_atomic(&path, |w| w.write_all(b"x")).unwrap();
    assert_eq!(std::fs::metadata(&path).unwrap().permissions().mode() & 0o777, 0o644);
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    write_atomic(&path, |w| w.write_all(b"y")).unwrap();
    assert_eq!(std::fs::metadata(&path).unwrap().permissions().mode() & 0o777, 0o600, "kept on replace");
}

#[test]
fn trajectory_csv_round_trips_bits() {
    let mut t = Trajectory::new(Topology::Line { nodes: 2 }, 0.1);
    t.push(&[DVec3::new(0.1, -0.0, 1e-300), DVec3::new(1.0 / 3.0, f64::MAX, -2.5e17)]);
    t.push(&[DVec3::new(std::f64::consts::PI, 0.0, 0.0), DVec3::splat(-1e-9)]);
    let mut buf = Vec::new();
    t.write_csv(&mut buf).unwrap();
    let text = String::from_utf8(buf).unwrap();
    assert!(text.starts_with("frame,particle,x,y,z\n0,0,0.1,-0.0,1e-300\n"), "{text}");
    let back = Trajectory::parse_csv(&text, t.topology).unwrap();
    assert_eq!(back.positions.len(), 4);
    for (a, b) in back.positions.iter().zip(&t.positions) {
        assert_eq!(a.to_array().map(f64::to_bits), b.to_array().map(f64::to_bits));
    }
}

#[test]
fn bad_trajectory_csv_names_the_line() {
    let cases = [
        ("", "empty"),
        ("x,y\n", "line 1"),
        ("frame,particle,x,y,z\n0,0,1,2\n", "line 2: expected 5 columns"),
        ("frame,particle,x,y,z\n0,0,1,2,nan\n", "line 2: z = 'nan'"),
        ("frame,particle,x,y,z\n0,1,1,2,3\n", "line 2: particle 1 out of order"),
        ("frame,particle,x,y,z\n0,0,1,2,3\n2,0,1,2,3\n", "line 3: frame 2 follows frame 0"),
        ("frame,particle,x,y,z\n0,0,1,2,3\n0,1,1,2,3\n1,0,1,2,3\n", "last frame has 1 particles"),
        ("frame,particle,x,y,z\n", "no rows"),
    ];
    for (text, want) in cases {
        let e = Trajectory::parse_csv(text, Topology::Points).unwrap_err();
        assert!(e.contains(want), "{text:?}: {e:?} lacks {want:?}");
    }
}
