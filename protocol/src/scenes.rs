//! The scenes of `configs/`, compiled into every binary, so that `tisph run
//! cavity_re100` and `tisph scenes` work from any working directory and from
//! an installed binary. A scene argument that names an existing file is read
//! from disk instead ([`crate::config::SceneConfig::load_scene`]).

/// Every scene of `configs/`: (name, TOML text).
const SCENES: &[(&str, &str)] = &[
    (
        "cavity2_antiparallel_re1000",
        include_str!("../../configs/cavity2_antiparallel_re1000.toml"),
    ),
    (
        "cavity2_antiparallel_re2000",
        include_str!("../../configs/cavity2_antiparallel_re2000.toml"),
    ),
    (
        "cavity2_parallel_re100",
        include_str!("../../configs/cavity2_parallel_re100.toml"),
    ),
    (
        "cavity2_parallel_re1000",
        include_str!("../../configs/cavity2_parallel_re1000.toml"),
    ),
    (
        "cavity4_block_re2500",
        include_str!("../../configs/cavity4_block_re2500.toml"),
    ),
    (
        "cavity_re100",
        include_str!("../../configs/cavity_re100.toml"),
    ),
    (
        "cavity_re1000",
        include_str!("../../configs/cavity_re1000.toml"),
    ),
    (
        "cavity_re400",
        include_str!("../../configs/cavity_re400.toml"),
    ),
    (
        "cylinder_oscillating",
        include_str!("../../configs/cylinder_oscillating.toml"),
    ),
    (
        "cylinder_start",
        include_str!("../../configs/cylinder_start.toml"),
    ),
    (
        "fish_four_aligned",
        include_str!("../../configs/fish_four_aligned.toml"),
    ),
    (
        "fish_four_staggered",
        include_str!("../../configs/fish_four_staggered.toml"),
    ),
    (
        "fish_free_swim",
        include_str!("../../configs/fish_free_swim.toml"),
    ),
    ("fish_pair", include_str!("../../configs/fish_pair.toml")),
    (
        "fish_single",
        include_str!("../../configs/fish_single.toml"),
    ),
    (
        "leech_single",
        include_str!("../../configs/leech_single.toml"),
    ),
    (
        "moving_block_re1000",
        include_str!("../../configs/moving_block_re1000.toml"),
    ),
    (
        "moving_cylinder_re1000",
        include_str!("../../configs/moving_cylinder_re1000.toml"),
    ),
];

/// The names of the built-in scenes, in alphabetical order.
pub fn names() -> impl Iterator<Item = &'static str> {
    SCENES.iter().map(|(name, _)| *name)
}

/// The TOML text of built-in scene `name` (with or without `.toml`).
pub fn built_in(name: &str) -> Option<&'static str> {
    let name = name.strip_suffix(".toml").unwrap_or(name);
    SCENES
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, text)| *text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_scene_of_configs_is_built_in_as_written() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
        let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| {
                let name = e.unwrap().file_name().to_string_lossy().into_owned();
                name.strip_suffix(".toml").map(str::to_string)
            })
            .collect();
        on_disk.sort();
        let built: Vec<&str> = names().collect();
        assert_eq!(built, on_disk, "configs/*.toml and the built-in scenes");
        for name in names() {
            let text = std::fs::read_to_string(dir.join(format!("{name}.toml"))).unwrap();
            assert_eq!(built_in(name), Some(text.as_str()), "{name}");
        }
        assert_eq!(built_in("cavity_re100.toml"), built_in("cavity_re100"));
        assert_eq!(built_in("no_such_scene"), None);
    }
}
