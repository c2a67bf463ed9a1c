# One PostgreSQL, one API + dashboard with no local solver, and N solver workers
# (docs/scale-out.md). Start with three workers:
#
#   docker compose up --build --scale worker=3
#
# then open http://localhost:8080. Workers may also run on other machines: point
# `catapult worker --database postgres://…` at the same database.
name: catapult

x-database: &database
  CATAPULT_DATABASE: postgres://catapult:catapult@db:5432/catapult

services:
  db:
    image: postgres:15-bookworm
    environment:
      POSTGRES_USER: catapult
      POSTGRES_PASSWORD: catapult
      POSTGRES_DB: catapult
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U catapult -d catapult"]
      interval: 2s
      timeout: 3s
      retries: 30

  api:
    build: .
    image: catapult:latest
    command: ["serve", "--bind", "0.0.0.0:8080", "--workers", "0"]
    environment:
      <<: *database
    ports:
      - "8080:8080"
    depends_on:
      db:
        condition: service_healthy

  worker:
    build: .
    image: catapult:latest
    command: ["worker"]
    environment:
      <<: *database
    # The image's health check asks the API; a worker serves no HTTP.
    healthcheck:
      disable: true
    # SIGTERM returns a worker's running jobs to the queue; give it time to do so.
    stop_grace_period: 20s
    depends_on:
      db:
        condition: service_healthy
      api:
        condition: service_started

volumes:
  pgdata:
