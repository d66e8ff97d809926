/* The part's memory, declared at export (casadi_rmpc.codegen.cortex_m4): @flash_kib@ KiB of flash
   at 0 and @ram_kib@ KiB of RAM at 0x20000000, @stack_kib@ KiB of it kept for the stack. A program
   that does not fit fails to link ("region ... overflowed"). */
MEMORY {
  FLASH (rx) : ORIGIN = 0x00000000, LENGTH = @flash_kib@K
  RAM (rwx) : ORIGIN = 0x20000000, LENGTH = @ram_kib@K
}
_estack = ORIGIN(RAM) + LENGTH(RAM);
SECTIONS {
  .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
  .text : { *(.text*) *(.rodata*) . = ALIGN(4); } > FLASH
  .ARM.exidx : { *(.ARM.exidx*) } > FLASH
  _sidata = LOADADDR(.data);
  .data : { _sdata = .; *(.data*) . = ALIGN(4); _edata = .; } > RAM AT > FLASH
  .bss (NOLOAD) : { _sbss = .; __bss_start__ = .; *(.bss*) *(COMMON) . = ALIGN(4); _ebss = .; __bss_end__ = .; } > RAM
  . = ALIGN(8);
  end = .;
  _end = .;
  .stack (NOLOAD) : { . = . + @stack_kib@K; } > RAM
}
