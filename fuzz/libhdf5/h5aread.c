/* libhdf5 1.10.8 (Debian 12) on mutated flight datasets found by
 * flight_dataset_fuzz, reading a root attribute as a variable-length string
 * (what cwp's reader does first), with HDF5 calls only, no cwp code:
 *  - h5aread_hang.h5, attribute "format": H5Aread spins in the global heap
 *    (H5Aread -> H5T__conv_vlen -> H5HG_read -> H5C_protect) for more than 60 s
 *    of CPU, without sanitizers;
 *  - h5hg_read_overflow.h5, attribute "config": H5HG_read copies ~320 KB
 *    between overlapping ranges past its 4104-byte heap buffers
 *    (AddressSanitizer: memcpy-param-overlap).
 *   clang -fsanitize=address h5aread.c -I/usr/include/hdf5/serial \
 *      -L/usr/lib/x86_64-linux-gnu/hdf5/serial -lhdf5
 *   timeout 60 ./a.out h5aread_hang.h5 format; ./a.out h5hg_read_overflow.h5 config
 */
#include <hdf5.h>
#include <stdio.h>

int main(int argc, char** argv) {
  if (argc != 3) return 2;
  H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
  hid_t f = H5Fopen(argv[1], H5F_ACC_RDONLY, H5P_DEFAULT);
  hid_t a = H5Aopen(f, argv[2], H5P_DEFAULT);
  hid_t t = H5Tcopy(H5T_C_S1);
  H5Tset_size(t, H5T_VARIABLE);
  H5Tset_cset(t, H5T_CSET_UTF8);
  char* buf = NULL;
  herr_t r = H5Aread(a, t, &buf);
  printf("file %lld attribute %lld read %d\n", (long long)f, (long long)a, (int)r);
  return 0;
}
