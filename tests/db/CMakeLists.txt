# The db layer (db/) on :memory: and on real SQLite files.
epsqc_add_test(epsqc_db_tests SOURCES db_test.cpp LIBS epsqc_db)
