# One image for every process of the fleet: `sgim broker`, `sgim teacher`, `sgim agent` (and any
# other `sgim` command). Its build is the one README.md gives for a machine without Docker,
# `cargo build --release --locked --bin sgim`, in two layers: the dependencies first, then the
# project's crates, so that a change to the project's sources rebuilds only the latter.
# tests/compose.rs checks this file against docker-compose.yml, the README and the workspace.
FROM rust:1.95-bookworm AS build
WORKDIR /src

# 1. The dependencies: the workspace's manifests, its lock file and the patched crates (vendor/,
#    through [patch.crates-io]), with stub sources (an empty lib.rs per crate, a main for the
#    `sgim` binary, a main per declared bench, the root package's too), built as the real build
#    does. This layer changes only when a manifest, Cargo.lock or vendor/ does.
COPY Cargo.toml Cargo.lock ./
COPY common/Cargo.toml common/
COPY agents/Cargo.toml agents/
COPY runner/Cargo.toml runner/
COPY teachers/Cargo.toml teachers/
COPY fleet/Cargo.toml fleet/
COPY broker/Cargo.toml broker/
COPY reports/Cargo.toml reports/
COPY physical/Cargo.toml physical/
COPY fuzz/Cargo.toml fuzz/
COPY vendor vendor
RUN set -eu; \
    for d in $(dirname */Cargo.toml); do \
      mkdir -p "$d/src"; : > "$d/src/lib.rs"; \
      for b in $(sed -n '/^\[\[bench\]\]/,/^name/ s/^name *= *"\([^"]*\)".*/\1/p' "$d/Cargo.toml"); do \
        mkdir -p "$d/benches"; echo 'fn main() {}' > "$d/benches/$b.rs"; \
      done; \
    done; \
    mkdir -p src; echo 'fn main() {}' > src/main.rs; \
    for b in $(sed -n '/^\[\[bench\]\]/,/^name/ s/^name *= *"\([^"]*\)".*/\1/p' Cargo.toml); do \
      mkdir -p benches; echo 'fn main() {}' > "benches/$b.rs"; \
    done
RUN cargo build --release --locked --bin sgim

# 2. The project's crates. The stubs go first (no stub may outlive its real file), and the real
#    sources are touched: COPY keeps the files' times, older than the stubs' build, and cargo
#    would otherwise take the stubs' artefacts for up to date.
RUN rm -rf src benches */src */benches
COPY . .
RUN find . -name '*.rs' -not -path './target/*' -not -path './vendor/*' -exec touch {} + \
    && cargo build --release --locked --bin sgim

FROM debian:bookworm-slim
# A user of its own: nothing runs as root. docker-compose.yml runs the services as the host's
# user instead (`user:`), so that what they write in the mounted results folder is the host
# user's; with `docker run`, give `--user "$(id -u):$(id -g)"` for the same.
RUN useradd --uid 1000 --create-home --shell /usr/sbin/nologin sgim
WORKDIR /sgim
COPY --from=build /src/target/release/sgim /usr/local/bin/sgim
# The services' relative paths (configs/setups/..., configs/zenoh/...) are read from here.
COPY configs ./configs
USER sgim
ENTRYPOINT ["sgim"]
