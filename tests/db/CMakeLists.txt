# The db layer (db/) on :memory: and on real SQLite files.
epsqc_add_test(epsqc_db_tests SOURCES db_test.cpp LIBS epsqc_db)
# The units search (Store::SearchUnits) on a real SQLite file: filters, paging, cursors, plans.
epsqc_add_test(epsqc_units_search_tests SOURCES units_search_test.cpp LIBS epsqc_db)
# The trace channel encodings (db/trace_codec.hpp): bit-exact round trips, hostile blobs.
epsqc_add_test(epsqc_trace_codec_tests SOURCES trace_codec_test.cpp LIBS epsqc_db)
