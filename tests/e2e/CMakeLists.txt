# The real `epsqc` binary as users and stations meet it, in child processes.

# The CLI: exit codes and one-line errors.
epsqc_add_test(epsqc_cli_tests SOURCES cli_test.cpp LIBS nlohmann_json::nlohmann_json RUNS_BINARY)

# `epsqc token`/`epsqc backup`, checked through the Store.
epsqc_add_test(epsqc_db_cli_tests SOURCES db_cli_test.cpp LIBS epsqc_db RUNS_BINARY)

# `epsqc migrate` between SQLite files and databases on the run's PostgreSQL server: the report,
# the refusals and their exit codes, no password printed.
epsqc_add_test(epsqc_migrate_cli_tests SOURCES migrate_cli_test.cpp LIBS epsqc_db RUNS_BINARY
               POSTGRES)

# `epsqc compare` and its HTML report in a headless browser.
epsqc_add_test(epsqc_compare_cli_tests SOURCES compare_cli_test.cpp LIBS epsqc_core RUNS_BINARY)

# `epsqc diagnose`, `fit` and `history`, and their HTML reports in a browser. The sanitizer build
# runs those that do not diagnose.
if(EPSQC_SANITIZE)
  set(filter "-LabCliTest.DiagnoseJson*:LabCliTest.ApplyBest*:LabCliTest.DiagnoseHtml*:LabCliTest.UntilAdequate*")
else()
  set(filter "*")
endif()
epsqc_add_test(epsqc_lab_cli_tests SOURCES lab_cli_test.cpp LIBS epsqc_core RUNS_BINARY
               FILTER ${filter} PROPERTIES TIMEOUT 300 COST 50)

# The daemon: `epsqc serve` on 127.0.0.1 with a temporary SQLite file, spoken to over real
# HTTP(S) (support/http_client.hpp), and the hostile requests, faults and bombs it must survive.
if(EPSQC_SANITIZE)
  set(filter "-ServerTest.ADiagnoseJob*")
else()
  set(filter "*")
endif()
epsqc_add_test(epsqc_server_tests SOURCES server_test.cpp hostile_test.cpp envelope_route_test.cpp
               LIBS epsqc_core epsqc_db epsqc_test_http RUNS_BINARY
               FILTER ${filter} PROPERTIES TIMEOUT 300)

# Statistical process control over real HTTP: units submitted, their control chart read back.
epsqc_add_test(epsqc_spc_server_tests SOURCES spc_test.cpp
               LIBS epsqc_core epsqc_db epsqc_test_http RUNS_BINARY PROPERTIES TIMEOUT 300)

# The shift exports over HTTP: the CSV and the Q-DAS DFQ of submitted units, read back by
# independent readers and counted against the shift report.
epsqc_add_test(epsqc_export_e2e_tests SOURCES export_test.cpp
               LIBS epsqc_core epsqc_db epsqc_test_http RUNS_BINARY PROPERTIES TIMEOUT 300)

# The daemon on PostgreSQL: two daemons on one database (the idempotency race between them, the
# shared record and report, a diagnosis whose daemon is killed finishing on the other), and
# PostgreSQL restarted under load (503, then served again).
# The sanitizer build leaves out the diagnosis taken over after a kill (minutes there).
if(EPSQC_SANITIZE)
  set(filter "-PostgresDaemons.ADiagnosis*")
else()
  set(filter "*")
endif()
epsqc_add_test(epsqc_postgres_e2e_tests SOURCES postgres_test.cpp
               LIBS epsqc_core epsqc_db epsqc_test_http RUNS_BINARY POSTGRES
               FILTER ${filter} PROPERTIES TIMEOUT 300)

# Two daemons on one PostgreSQL behind haproxy, configured by deploy/haproxy/haproxy.cfg as
# shipped: a daemon killed with SIGKILL under the load of five stations and restarted, three
# times; no acknowledged submission lost or stored twice. And PostgreSQL stopped under them: 503
# with Retry-After, then served again. Debian's haproxy must be installed (a missing one fails
# the test).
epsqc_add_test(epsqc_failover_e2e_tests SOURCES failover_test.cpp
               LIBS epsqc_core epsqc_db epsqc_test_http RUNS_BINARY POSTGRES
               PROPERTIES TIMEOUT 600)
