//! Which settings each device of a stream is tracked with, and when its mode must be set:
//! the [`SettingsBook`] (the page's, the remembered, the defaults), a watch over the stream
//! for new devices and changed Infos ([`InfoWatch`]), and [`DeviceModes`], which says
//! before each chunk which `StreamTracker::set_mode` calls it needs. Kept apart from the
//! settings themselves because this part follows a stream; that part follows a form.

use std::collections::{BTreeMap, BTreeSet};

use laptrace_core::protocol::{Decoder, Event, Info, Message, ProfileId};
use laptrace_core::stream::TrackingMode;

use super::settings::{DeviceIdentity, DeviceSettings, ModeChoice};

/// Every device's settings as far as they are known: set for this page (a session's
/// recorded setup, the form), remembered (`localStorage`, by [`DeviceIdentity`]), or the
/// defaults ([`DeviceSettings::default_for`] in `default_mode`).
#[derive(Clone, Debug, PartialEq)]
pub struct SettingsBook {
    /// By device id, ahead of everything else.
    pub by_device: BTreeMap<u8, DeviceSettings>,
    /// By [`DeviceIdentity::storage_key`].
    pub by_key: BTreeMap<String, DeviceSettings>,
    /// The mode of a device nothing is known about.
    pub default_mode: ModeChoice,
}

impl Default for SettingsBook {
    /// Nothing known; unknown devices are instruments.
    fn default() -> Self {
        Self::with_default_mode(ModeChoice::Instrument)
    }
}

impl SettingsBook {
    /// Nothing known; unknown devices in `default_mode`.
    pub fn with_default_mode(default_mode: ModeChoice) -> Self {
        Self {
            by_device: BTreeMap::new(),
            by_key: BTreeMap::new(),
            default_mode,
        }
    }

    /// The settings of `device_id`, whose Info (if one was seen) names `identity`.
    pub fn resolve(&self, device_id: u8, identity: Option<DeviceIdentity>) -> DeviceSettings {
        self.by_device
            .get(&device_id)
            .or_else(|| self.by_key.get(&identity?.storage_key()))
            .copied()
            .unwrap_or_else(|| DeviceSettings {
                mode: self.default_mode,
                ..DeviceSettings::default_for(device_id)
            })
    }
}

/// What [`InfoWatch::push`] found in a chunk of the stream.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NewDevices {
    /// Devices whose first frame (Info or Sample) is in this chunk.
    pub first_seen: Vec<u8>,
    /// Infos that are new or changed (a repeated Info is not listed).
    pub infos: Vec<Info>,
}

/// Watches a stream for devices and their Info messages, ahead of the tracker: fed the
/// same chunks just before it, so a device's mode can be set before its first sample is
/// tracked ([`laptrace_core::stream::StreamTracker::set_mode`] also takes devices not
/// seen yet).
#[derive(Clone, Debug, Default)]
pub struct InfoWatch {
    decoder: Decoder,
    seen: BTreeSet<u8>,
    infos: BTreeMap<u8, Info>,
}

impl InfoWatch {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn push(&mut self, bytes: &[u8]) -> NewDevices {
        let Self {
            decoder,
            seen,
            infos,
        } = self;
        let mut found = NewDevices::default();
        decoder.push(bytes, |event| {
            let id = match &event {
                Event::Message(Message::Sample(sample)) => sample.device_id,
                Event::Message(Message::Info(info)) => {
                    if infos.insert(info.device_id, *info) != Some(*info) {
                        found.infos.push(*info);
                    }
                    info.device_id
                }
                _ => return,
            };
            if seen.insert(id) {
                found.first_seen.push(id);
            }
        });
        found
    }

    /// The last Info of `device_id`.
    pub fn info(&self, device_id: u8) -> Option<&Info> {
        self.infos.get(&device_id)
    }

    pub fn identity(&self, device_id: u8) -> Option<DeviceIdentity> {
        self.info(device_id).map(DeviceIdentity::from_info)
    }
}

/// Which settings each device of a stream is tracked with: watches the stream ahead of the
/// tracker ([`InfoWatch`]) and says when a device's mode must be (re)set, on its first
/// frame and whenever its Info changes what the [`SettingsBook`] gives it.
#[derive(Clone, Debug, Default)]
pub struct DeviceModes {
    watch: InfoWatch,
    applied: BTreeMap<u8, (DeviceSettings, ProfileId)>,
}

impl DeviceModes {
    pub fn new() -> Self {
        Self::default()
    }

    /// Call with each chunk just before the tracker gets it; returns the modes to set
    /// (`StreamTracker::set_mode`) before pushing it, and takes them as applied.
    pub fn before_push(&mut self, bytes: &[u8], book: &SettingsBook) -> Vec<(u8, TrackingMode)> {
        let found = self.watch.push(bytes);
        let mut ids: Vec<u8> = found.first_seen;
        ids.extend(found.infos.iter().map(|info| info.device_id));
        ids.sort_unstable();
        ids.dedup();
        ids.into_iter()
            .filter_map(|id| {
                let settings = book.resolve(id, self.watch.identity(id));
                let profile = self.profile(id);
                let wanted = (settings, profile);
                if self.applied.get(&id) == Some(&wanted) {
                    return None;
                }
                self.applied.insert(id, wanted);
                Some((id, settings.tracking_mode(profile)))
            })
            .collect()
    }

    /// New settings for `device_id` (from the form), written into `book` (under the
    /// device's identity once its Info is known, by id before): the mode to set now, and
    /// the `localStorage` key to remember them under, if there is an identity.
    pub fn change(
        &mut self,
        device_id: u8,
        settings: DeviceSettings,
        book: &mut SettingsBook,
    ) -> (TrackingMode, Option<String>) {
        let profile = self.profile(device_id);
        self.applied.insert(device_id, (settings, profile));
        let key = self
            .identity(device_id)
            .map(|identity| identity.storage_key());
        match &key {
            Some(key) => {
                book.by_device.remove(&device_id);
                book.by_key.insert(key.clone(), settings);
            }
            None => {
                book.by_device.insert(device_id, settings);
            }
        }
        (settings.tracking_mode(profile), key)
    }

    /// The settings `device_id` is tracked with.
    pub fn settings(&self, device_id: u8) -> Option<DeviceSettings> {
        self.applied.get(&device_id).map(|(s, _)| *s)
    }

    /// Devices seen, by id.
    pub fn devices(&self) -> impl Iterator<Item = (u8, DeviceSettings)> + '_ {
        self.applied.iter().map(|(&id, (s, _))| (id, *s))
    }

    pub fn identity(&self, device_id: u8) -> Option<DeviceIdentity> {
        self.watch.identity(device_id)
    }

    fn profile(&self, device_id: u8) -> ProfileId {
        self.watch
            .info(device_id)
            .map_or(ProfileId::Unknown, |info| info.profile)
    }
}

#[cfg(test)]
mod tests {
    use laptrace_core::instrument::ShaftAxis;

    use super::*;

    #[test]
    fn the_book_prefers_the_page_then_the_stored_record_then_the_defaults() {
        let identity = DeviceIdentity {
            device_id: 1,
            profile: ProfileId::Mpu6050,
        };
        let mut book = SettingsBook::default();
        assert_eq!(
            book.resolve(1, Some(identity)),
            DeviceSettings::default_for(1)
        );
        let stored = DeviceSettings::parse("instrument", "-y", "350", "0, 30, 0").unwrap();
        book.by_key.insert(identity.storage_key(), stored);
        assert_eq!(book.resolve(1, Some(identity)), stored);
        assert_eq!(book.resolve(1, None), DeviceSettings::default_for(1));
        let session = DeviceSettings::parse("free", "x", "400", "0").unwrap();
        book.by_device.insert(1, session);
        assert_eq!(book.resolve(1, Some(identity)), session);
        match stored.tracking_mode(ProfileId::Mpu6050) {
            TrackingMode::Instrument(settings) => {
                assert_eq!(settings.geometry.shaft_axis, ShaftAxis::NegY);
                assert!((settings.geometry.sensor_to_tip_m - 0.35).abs() < 1e-12);
            }
            TrackingMode::Free => panic!("instrument settings gave free mode"),
        }
        assert_eq!(
            session.tracking_mode(ProfileId::SeedAnalog),
            TrackingMode::Free
        );
    }

    #[test]
    fn the_watch_finds_new_devices_and_changed_infos_across_chunks() {
        use laptrace_core::protocol::encode;
        use laptrace_core::sim::{Instruments, SimConfig, Simulator};
        let mut sim = Simulator::new(SimConfig {
            instruments: Instruments::BOX_TRAINER_PAIR,
            ..SimConfig::default()
        });
        let mut bytes = Vec::new();
        sim.encode_periods(10, None, &mut bytes);
        for info in sim.infos() {
            encode(&Message::Info(info), &mut bytes);
        }
        let mut watch = InfoWatch::new();
        let mut first = Vec::new();
        let mut infos = Vec::new();
        for chunk in bytes.chunks(7) {
            let found = watch.push(chunk);
            first.extend(found.first_seen);
            infos.extend(found.infos);
        }
        assert_eq!(first, [0, 1]);
        // The repeated Infos are not news.
        assert_eq!(
            infos.iter().map(|i| i.device_id).collect::<Vec<_>>(),
            [0, 1]
        );
        assert_eq!(
            watch.identity(1).unwrap().storage_key(),
            "laptrace.device.v1.seed-analog.1"
        );
        assert_eq!(watch.identity(2), None);
    }

    #[test]
    fn modes_are_set_once_per_device_and_again_when_its_info_changes() {
        use laptrace_core::protocol::encode;
        let info = |device_id, profile| Info {
            device_id,
            firmware_version: [0, 1, 0],
            profile,
            sample_rate_hz: 1000,
            adc_ref_mv: 3300,
            adc_bits: 10,
            oversampling: 1,
        };
        let frames = |messages: &[Message]| {
            let mut bytes = Vec::new();
            for m in messages {
                encode(m, &mut bytes);
            }
            bytes
        };
        let mut book = SettingsBook::default();
        let stored = DeviceSettings::parse("free", "x", "400", "0").unwrap();
        let mpu = DeviceIdentity {
            device_id: 1,
            profile: ProfileId::Mpu6050,
        };
        book.by_key.insert(mpu.storage_key(), stored);
        let mut modes = DeviceModes::new();
        let first = frames(&[
            Message::Info(info(0, ProfileId::SeedAnalog)),
            Message::Info(info(1, ProfileId::SeedAnalog)),
        ]);
        let set = modes.before_push(&first, &book);
        assert_eq!(set.iter().map(|(id, _)| *id).collect::<Vec<_>>(), [0, 1]);
        assert!(set
            .iter()
            .all(|(_, m)| matches!(m, TrackingMode::Instrument(_))));
        // The same Infos again: nothing to do.
        assert!(modes.before_push(&first, &book).is_empty());
        // Device 1 turns out to be another board, remembered as free.
        let changed = frames(&[Message::Info(info(1, ProfileId::Mpu6050))]);
        assert_eq!(
            modes.before_push(&changed, &book),
            [(1, TrackingMode::Free)]
        );
        assert_eq!(modes.settings(1), Some(stored));
        assert_eq!(modes.identity(1), Some(mpu));
        // The form's change is taken as applied, and remembered under the identity.
        let (mode, key) = modes.change(0, stored, &mut book);
        assert_eq!(mode, TrackingMode::Free);
        assert_eq!(key.as_deref(), Some("laptrace.device.v1.seed-analog.0"));
        let again = frames(&[Message::Info(info(0, ProfileId::SeedAnalog))]);
        assert!(modes.before_push(&again, &book).is_empty());
        assert_eq!(
            modes.devices().map(|(id, _)| id).collect::<Vec<_>>(),
            [0, 1]
        );
        // A device without an Info yet is remembered by id for this page.
        let mut unnamed = DeviceModes::new();
        let (_, key) = unnamed.change(5, stored, &mut book);
        assert_eq!(key, None);
        assert_eq!(book.resolve(5, None), stored);
    }
}
