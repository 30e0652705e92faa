# The db layer (db/) on :memory:, on real SQLite files and on the run's PostgreSQL server.
epsqc_add_test(epsqc_db_tests SOURCES db_test.cpp schema_test.cpp LIBS epsqc_db POSTGRES)
# The units search (Store::SearchUnits) on a real SQLite file and on PostgreSQL: filters, paging, cursors, plans.
epsqc_add_test(epsqc_units_search_tests SOURCES units_search_test.cpp LIBS epsqc_db POSTGRES)
# The PostgreSQL test harness itself (support/postgres_server.hpp, test_postgres.hpp), with libpq
# directly: fresh databases on the shared server, and servers of its own stopped, killed and
# restarted.
epsqc_add_test(epsqc_postgres_harness_tests SOURCES postgres_harness_test.cpp POSTGRES)
# The trace channel encodings (db/trace_codec.hpp): bit-exact round trips, hostile blobs.
epsqc_add_test(epsqc_trace_codec_tests SOURCES trace_codec_test.cpp LIBS epsqc_db)
# Copying a whole store between backends (db/copy.hpp, `epsqc migrate`): SQLite files and fresh
# databases on the run's PostgreSQL server; 1000 measurements there and back (~10 s).
epsqc_add_test(epsqc_copy_tests SOURCES copy_test.cpp LIBS epsqc_db POSTGRES PROPERTIES TIMEOUT 300)
