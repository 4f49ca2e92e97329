//! `gyrolat probe --udev`: the udev rule that names a port's USB adapter `/dev/imu`, in the
//! shape of the example the package ships (`/usr/share/gyrolat/99-gyrolat-imu.rules`), from
//! what sysfs says of the adapter: its vendor, product and serial number.

use std::fs;
use std::path::{Path, PathBuf};

/// The rule for `device` (a tty, or a link to one), reading sysfs at `sys` (`/sys`; a copy of
/// its shape in tests). `Err` says why there is none: not a tty sysfs knows, not on USB.
pub(crate) fn rule(device: &Path, sys: &Path) -> Result<String, String> {
    let real = fs::canonicalize(device).map_err(|e| format!("{}: {e}", device.display()))?;
    let name = real
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| format!("{}: not a device name", real.display()))?;
    let parent = fs::canonicalize(sys.join("class/tty").join(name).join("device"))
        .map_err(|_| format!("{name}: sysfs knows no device under it (a pty has none)"))?;
    let usb = parent
        .ancestors()
        .find(|d| d.join("idVendor").is_file() && d.join("idProduct").is_file())
        .ok_or_else(|| {
            format!(
                "{name} is not on USB ({}): its name stays the same across boots, use it as it is",
                parent.display()
            )
        })?;
    let attr = |dir: &Path, file: &str| {
        fs::read_to_string(dir.join(file))
            .ok()
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty())
    };
    let id = |file: &str| {
        attr(usb, file)
            .filter(|v| plain(v))
            .ok_or_else(|| format!("{name}: its USB device {} has no {file}", usb.display()))
    };
    let (vendor, product) = (id("idVendor")?, id("idProduct")?);
    let serial = attr(usb, "serial");
    // The adapter's own words, for the comment only: anything but plain text (a line break
    // would end the comment and start a rule) is replaced.
    let what = [attr(usb, "manufacturer"), attr(usb, "product")]
        .into_iter()
        .flatten()
        .collect::<Vec<_>>()
        .join(" ")
        .chars()
        .map(|c| {
            if c == ' ' || plain(&c.to_string()) {
                c
            } else {
                '?'
            }
        })
        .collect::<String>();
    // An adapter of several ports (an FT4232H has four) tells them apart by the interface the
    // tty hangs from; its number is in the environment udev's serial rules set, since every
    // ATTRS of a rule must match on one device of the walk.
    let interface = interface_of(usb, &parent)
        .filter(|_| attr(usb, "bNumInterfaces").is_some_and(|n| n != "1"))
        .and_then(|i| attr(&i, "bInterfaceNumber"))
        .filter(|n| plain(n));

    let mut s = format!(
        "# /etc/udev/rules.d/99-gyrolat-imu.rules: /dev/imu for {name}, {what} ({vendor}:{product}"
    );
    s += &match &serial {
        Some(n) if plain(n) => format!(", serial {n})\n"),
        Some(_) => {
            ")\n# Its serial number has characters a rule cannot match as they are, so it is \
                    left out: any adapter of this kind gets the name (the last one plugged in).\n"
                .to_string()
        }
        None => ")\n# It has no serial number: any adapter of this kind gets the name (the last \
                 one plugged in).\n"
            .to_string(),
    };
    let serial = serial.filter(|n| plain(n));
    s += "# Then: udevadm control --reload && udevadm trigger --subsystem-match=tty, and set\n";
    s += "# [source] device = \"/dev/imu\".\n";
    s += &format!(
        "SUBSYSTEM==\"tty\", ATTRS{{idVendor}}==\"{vendor}\", ATTRS{{idProduct}}==\"{product}\""
    );
    if let Some(n) = &serial {
        s += &format!(", ATTRS{{serial}}==\"{n}\"");
    }
    if let Some(i) = &interface {
        s += &format!(", ENV{{ID_USB_INTERFACE_NUM}}==\"{i}\"");
    }
    s += ", SYMLINK+=\"imu\", GROUP=\"dialout\", MODE=\"0660\"\n";
    Ok(s)
}

/// The USB interface under `usb` that `parent` hangs from.
fn interface_of(usb: &Path, parent: &Path) -> Option<PathBuf> {
    parent
        .ancestors()
        .find(|d| d.parent() == Some(usb))
        .map(Path::to_path_buf)
}

/// A value that can stand in a rule's quotes as it is: no quote, backslash, glob or control
/// character (a serial number that has one is left out rather than matched wrongly).
fn plain(v: &str) -> bool {
    v.chars()
        .all(|c| c.is_ascii_graphic() && !matches!(c, '"' | '\\' | '*' | '?' | '[' | ']' | '|'))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::symlink;

    /// A sysfs of one FTDI adapter as the kernel lays it out: the tty's `device` link to the
    /// ftdi_sio port under the USB interface under the USB device.
    fn ftdi(root: &Path, serial: Option<&str>, interfaces: &str) -> PathBuf {
        let usb = root.join("devices/pci0000:00/0000:00:14.0/usb1/1-2");
        let port = usb.join("1-2:1.0/ttyUSB0");
        fs::create_dir_all(port.join("tty/ttyUSB0")).unwrap();
        for (f, v) in [
            ("idVendor", "0403"),
            ("idProduct", "6001"),
            ("manufacturer", "FTDI"),
            ("product", "FT232R USB UART"),
            ("bNumInterfaces", interfaces),
        ] {
            fs::write(usb.join(f), format!("{v}\n")).unwrap();
        }
        if let Some(s) = serial {
            fs::write(usb.join("serial"), format!("{s}\n")).unwrap();
        }
        fs::write(usb.join("1-2:1.0/bInterfaceNumber"), "00\n").unwrap();
        fs::create_dir_all(root.join("class/tty")).unwrap();
        symlink(port.join("tty/ttyUSB0"), root.join("class/tty/ttyUSB0")).unwrap();
        symlink(&port, port.join("tty/ttyUSB0/device")).unwrap();
        let dev = root.join("dev");
        fs::create_dir_all(&dev).unwrap();
        fs::write(dev.join("ttyUSB0"), "").unwrap();
        symlink(dev.join("ttyUSB0"), dev.join("imu-link")).unwrap();
        dev.join("imu-link")
    }

    #[test]
    fn an_ftdi_adapter_gets_a_rule_by_its_serial_number() {
        let dir = tempfile::tempdir().unwrap();
        let device = ftdi(dir.path(), Some("A50285BI"), " 1");
        let r = rule(&device, dir.path()).unwrap();
        let last = r.lines().last().unwrap();
        assert_eq!(
            last,
            "SUBSYSTEM==\"tty\", ATTRS{idVendor}==\"0403\", ATTRS{idProduct}==\"6001\", \
             ATTRS{serial}==\"A50285BI\", SYMLINK+=\"imu\", GROUP=\"dialout\", MODE=\"0660\""
        );
        assert!(r.contains("ttyUSB0, FTDI FT232R USB UART (0403:6001, serial A50285BI)"));
        // The shipped example's rules have the same shape.
        let example = include_str!("../../../config/99-gyrolat-imu.rules");
        let shape = |l: &str| l.replace("CHANGE-ME", "A50285BI").replace("6014", "6001");
        assert!(example.lines().any(|l| shape(l) == last), "{example}");
    }

    #[test]
    fn no_serial_number_or_several_ports_are_said() {
        let dir = tempfile::tempdir().unwrap();
        let device = ftdi(dir.path(), None, "4");
        let r = rule(&device, dir.path()).unwrap();
        assert!(r.contains("no serial number"), "{r}");
        assert!(
            r.lines()
                .all(|l| l.starts_with('#') || l.starts_with("SUBSYSTEM")),
            "{r}"
        );
        assert!(!r.contains("ATTRS{serial}"), "{r}");
        assert!(r.contains("ENV{ID_USB_INTERFACE_NUM}==\"00\""), "{r}");
        let dir = tempfile::tempdir().unwrap();
        let device = ftdi(dir.path(), Some("bad\"serial"), "1");
        let r = rule(&device, dir.path()).unwrap();
        assert!(
            !r.contains("ATTRS{serial}") && r.contains("cannot match"),
            "{r}"
        );
        // A product string with a line break stays in its comment.
        let usb = dir.path().join("devices/pci0000:00/0000:00:14.0/usb1/1-2");
        std::fs::write(
            usb.join("product"),
            "FT232R\nSUBSYSTEM==\"tty\", RUN+=\"/bin/sh\"\n",
        )
        .unwrap();
        let r = rule(&device, dir.path()).unwrap();
        assert_eq!(r.lines().filter(|l| !l.starts_with('#')).count(), 1, "{r}");
        assert!(
            r.lines().all(|l| l.starts_with('#') || !l.contains("RUN")),
            "{r}"
        );
    }

    #[test]
    fn a_port_not_on_usb_or_unknown_to_sysfs_is_said() {
        let dir = tempfile::tempdir().unwrap();
        let port = dir
            .path()
            .join("devices/platform/3100000.serial/tty/ttyTHS1");
        fs::create_dir_all(&port).unwrap();
        fs::create_dir_all(dir.path().join("class/tty/ttyTHS1")).unwrap();
        symlink(
            port.parent().unwrap().parent().unwrap(),
            dir.path().join("class/tty/ttyTHS1/device"),
        )
        .unwrap();
        fs::write(dir.path().join("ttyTHS1"), "").unwrap();
        let e = rule(&dir.path().join("ttyTHS1"), dir.path()).unwrap_err();
        assert!(e.contains("ttyTHS1 is not on USB"), "{e}");
        fs::write(dir.path().join("ttyX9"), "").unwrap();
        let e = rule(&dir.path().join("ttyX9"), dir.path()).unwrap_err();
        assert!(e.contains("sysfs knows no device"), "{e}");
        let e = rule(&dir.path().join("absent"), dir.path()).unwrap_err();
        assert!(e.contains("absent"), "{e}");
    }
}
