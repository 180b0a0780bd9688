# One image for every process of the fleet: `sgim broker`, `sgim teacher`, `sgim agent`.
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked --bin sgim

FROM debian:bookworm-slim
WORKDIR /sgim
COPY --from=build /src/target/release/sgim /usr/local/bin/sgim
COPY configs ./configs
ENTRYPOINT ["sgim"]
